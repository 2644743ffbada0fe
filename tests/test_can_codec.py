"""Codec: DBC contents, bit-exact agreement with cantools, round trips, every rejection reason, fuzz."""
import math
import random
import struct

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil_bridge.can import codec
from hil_bridge.can.codec import (
    GROUP_FIELDS, Mode, Reason, Receiver, Transmitter, firmware_receiver, group_layouts,
    load_database, monitor_receiver, plant_receiver, quantize)
from hil_bridge.can.e2e import e2e_crc

# documented resolution (one LSB) per sensor / actuator field
SENSOR_LSB = {"u_fps": 1e-4, "v_fps": 1e-4, "w_fps": 1e-4, "zdot_fps": 1e-4, "p_rps": 1e-5,
              "q_rps": 1e-5, "r_rps": 1e-5, "psidot_rps": 1e-5, "phi_rad": 1e-5, "theta_rad": 1e-5,
              "psi_rad": 1e-5, "x_ft": 1e-3, "y_ft": 1e-3, "z_ft": 1e-3}
SENSOR_RANGE = {"u_fps": 50, "v_fps": 50, "w_fps": 50, "zdot_fps": 50, "p_rps": 5, "q_rps": 5,
                "r_rps": 5, "psidot_rps": 5, "phi_rad": math.pi, "theta_rad": math.pi,
                "psi_rad": math.pi, "x_ft": 32808.4, "y_ft": 32808.4, "z_ft": 1000.0}


def _msg(**kwargs):
    kwargs.setdefault("is_extended_id", False)
    kwargs.setdefault("check", False)
    return can.Message(**kwargs)


def _craft(name, fields, tick12=0, alive=0, good_crc=True):
    """Frame bytes built by cantools from raw-ish physical values (header included), E2E CRC added."""
    db = load_database()
    msg = db.get_message_by_name(name)
    values = {s.name: 0 for s in msg.signals}
    values.update(fields)
    values.update(crc8=0, alive=alive, tick12=tick12)
    data = bytearray(msg.encode(values, strict=False))
    data_id = int(msg.dbc.attributes["E2EDataID"].value)
    data[0] = e2e_crc(data_id, data) ^ (0 if good_crc else 1)
    return _msg(arbitration_id=msg.frame_id, data=data, is_fd=msg.is_fd)


# ---------------------------------------------------------------------------------------------
def test_dbc_contract():
    db = load_database()
    ids = {m.name: m for m in db.messages}
    for name, m in ids.items():
        assert m.cycle_time in (20, 100, 1000), name
        assert not m.is_extended_frame
        assert [s.name for s in m.signals[:3]] == ["crc8", "alive", "tick12"]
    # theta at a lower rate than the status (the firmware's per-tick values are in its CSV)
    assert all(ids[f"THETA_{c}"].cycle_time == 1000 for c in ("COURSE", "DEPTH", "SURGE"))
    assert ids["FW_STATUS"].cycle_time == ids["FW_COUNTERS"].cycle_time == 100
    assert ids["SENS_UV"].cycle_time == 20 and ids["HIL_SYNC"].cycle_time == 20
    data_ids = [int(m.dbc.attributes["E2EDataID"].value) for m in db.messages]
    assert len(set(data_ids)) == len(data_ids)
    # 10 km mission, depth 0..1000 ft
    x = ids["SENS_X"].get_signal_by_name("x_ft")
    assert x.minimum <= -32808.4 and x.maximum >= 32808.4 and x.scale <= 0.01
    z = ids["SENS_PSI_Z"].get_signal_by_name("z_ft")
    assert z.minimum <= 0 and z.maximum >= 1000
    for g, fields in GROUP_FIELDS.items():
        assert sum(len(lay.signals) for lay in group_layouts(g)) == len(fields)
    assert ids["FW_STATUS"].get_signal_by_name("fw_mode").choices[3] == "FAILSAFE"
    units = {s.name: s.unit for m in db.messages for s in m.signals}
    for f in codec.SENSOR_FIELDS + codec.ACTUATOR_FIELDS:
        assert units[f] == {"fps": "ft/s", "rps": "rad/s", "ft": "ft", "rad": "rad",
                            "rpm": "rpm"}[f.rsplit("_", 1)[1]], f
    assert Mode.FAILSAFE == 3


def _random_value(s, rng):
    if s.is_float:
        return float(np.float32(rng.gauss(0, 1) * 10 ** rng.uniform(-6, 6)))
    raw = rng.randint(s.raw_min, s.raw_max)
    v = raw * s.scale + s.offset + rng.uniform(-0.49, 0.49) * s.scale
    return min(max(v, s.minimum), s.maximum)


@pytest.mark.parametrize("group", list(GROUP_FIELDS))
def test_packing_bit_exact_with_cantools(group):
    db = load_database()
    rng = random.Random(hash(group) & 0xFFFF)
    tx = Transmitter(group)
    rx = Receiver([group])
    for trial in range(300):
        tick = rng.randrange(0, 1 << 32)
        values = [0.0] * len(GROUP_FIELDS[group])
        for lay in tx.layouts:
            for s in lay.signals:
                values[s.field_index] = _random_value(s, rng)
        alive = list(tx.alive)
        msgs = tx.encode(values, tick)
        for lay, m, a in zip(tx.layouts, msgs, alive):
            cm = db.get_message_by_frame_id(lay.frame_id)
            d = {"crc8": m.data[0], "alive": a, "tick12": tick % 4096}
            if lay.session_sig is not None:
                d["session"] = tx.session
            for s in lay.signals:
                if s.name in ("sync_tick_hi", "fw_tick_hi"):
                    d[s.name] = tick >> 12
                else:
                    d[s.name] = values[s.field_index]
            assert bytes(cm.encode(d, strict=True)) == bytes(m.data), (lay.name, d)
            dec = cm.decode(bytes(m.data), decode_choices=False)
            rx.reset()
            assert rx.feed(m) == Reason.ACCEPTED
            for s in lay.signals:
                got = rx.values[group][s.field_index]
                if s.name in ("sync_tick_hi", "fw_tick_hi"):
                    assert got == tick
                else:
                    assert got == dec[s.name], (lay.name, s.name)


sensor_vec = st.tuples(*[st.floats(-SENSOR_RANGE[f], SENSOR_RANGE[f]) if f != "z_ft"
                         else st.floats(0.0, 1000.0) for f in codec.SENSOR_FIELDS])


@settings(max_examples=300, deadline=None)
@given(y=sensor_vec, tick=st.integers(0, 2**32 - 1))
def test_sensor_round_trip_within_resolution(y, tick):
    tx = Transmitter("sensor")
    rx = firmware_receiver()
    rx.expect(tick)
    for m in tx.encode(y, tick):
        assert rx.feed(m) == Reason.ACCEPTED
    assert rx.complete("sensor", tick)
    lsb = np.array([SENSOR_LSB[f] for f in codec.SENSOR_FIELDS])
    err = np.abs(rx.values["sensor"] - np.array(y))
    assert np.all(err <= 0.5 * lsb * (1 + 1e-6) + 1e-12 * np.abs(y)), err / lsb
    np.testing.assert_array_equal(rx.values["sensor"], quantize("sensor", y))


@settings(max_examples=200, deadline=None)
@given(u=st.tuples(*[st.floats(-0.4, 0.4)] * 4, st.floats(110.0, 750.0)),
       th=st.lists(st.floats(-1e6, 1e6, width=32), min_size=12, max_size=12),
       mode=st.sampled_from(list(Mode)), faults=st.integers(0, 0xFFFF),
       ovf=st.integers(0, 2**20 - 1), rej=st.integers(0, 2**20 - 1),
       tick=st.integers(0, 2**32 - 1))
def test_firmware_to_plant_round_trip(u, th, mode, faults, ovf, rej, tick):
    rx = plant_receiver()
    rx.expect(tick)
    for g, vec in (("actuator", u), ("theta", th), ("status", (mode, faults, ovf, rej, 0))):
        for m in Transmitter(g).encode(vec, tick):
            assert rx.feed(m) == Reason.ACCEPTED
    lsb = np.array([1e-6] * 4 + [1e-3])
    assert np.all(np.abs(rx.values["actuator"] - np.array(u)) <= 0.5 * lsb * (1 + 1e-6))
    np.testing.assert_array_equal(rx.values["theta"], np.array(th, dtype=np.float32))
    np.testing.assert_array_equal(rx.values["status"], [mode, faults, ovf, rej, tick])


def test_transmitter_saturates_and_marks_non_finite():
    tx = Transmitter("actuator")
    rx = plant_receiver()
    tx.encode([0.7, -0.9, 0.0, 0.0, 5000.0], 1)
    assert tx.saturated == 3 and tx.non_finite == 0
    for m in tx.messages:
        assert rx.feed(m) == Reason.ACCEPTED
    np.testing.assert_allclose(rx.values["actuator"], [0.4, -0.4, 0, 0, 800], atol=1e-12)
    before = rx.values["actuator"].copy()
    msgs = tx.encode([math.nan, 0.0, math.inf, -math.inf, 300.0], 2)
    assert tx.non_finite == 3
    assert [rx.feed(m) for m in msgs] == [Reason.OUT_OF_RANGE, Reason.OUT_OF_RANGE, Reason.ACCEPTED]
    np.testing.assert_array_equal(rx.values["actuator"][:4], before[:4])  # nothing used
    assert rx.values["actuator"][4] == 300.0
    th = Transmitter("theta")
    msgs = th.encode([math.nan] + [0.0] * 11, 3)
    assert rx.feed(msgs[0]) == Reason.OUT_OF_RANGE
    assert rx.feed(msgs[1]) == Reason.ACCEPTED


def test_angles_are_wrapped_not_saturated():
    tx = Transmitter("sensor")
    rx = firmware_receiver()
    y = np.zeros(14)
    i_psi, i_phi = codec.SENSOR_FIELDS.index("psi_rad"), codec.SENSOR_FIELDS.index("phi_rad")
    y[i_psi], y[i_phi] = 7.0, -4.0 * math.pi - 0.25
    for m in tx.encode(y, 0):
        assert rx.feed(m) == Reason.ACCEPTED
    assert tx.saturated == 0
    assert abs(rx.values["sensor"][i_psi] - (7.0 - 2 * math.pi)) <= 0.5e-5
    assert abs(rx.values["sensor"][i_phi] + 0.25) <= 0.5e-5
    np.testing.assert_array_equal(quantize("sensor", y), rx.values["sensor"])


def test_every_rejection_reason_counted():
    rx = firmware_receiver()
    tx = Transmitter("sensor")
    y = np.linspace(-1, 1, 14)
    m0 = [_msg(arbitration_id=m.arbitration_id, data=bytes(m.data))
          for m in tx.encode(y, 100)]
    rx.expect(100)
    assert rx.feed(m0[0]) == Reason.ACCEPTED
    # unknown ID: unlisted standard ID, extended ID, a frame of another direction
    assert rx.feed(_msg(arbitration_id=0x7FF, data=bytes(8))) == Reason.UNKNOWN_ID
    assert rx.feed(_msg(arbitration_id=0x100, data=bytes(m0[0].data),
                        is_extended_id=True)) == Reason.UNKNOWN_ID
    act = Transmitter("actuator").encode([0] * 5, 100)[0]
    assert rx.feed(act) == Reason.UNKNOWN_ID
    # bad frame: remote and error frames
    assert rx.feed(_msg(arbitration_id=0x100, is_remote_frame=True, dlc=8)) == Reason.BAD_FRAME
    assert rx.feed(_msg(arbitration_id=0x100, is_error_frame=True)) == Reason.BAD_FRAME
    assert rx.feed(object()) == Reason.BAD_FRAME
    # bad length
    assert rx.feed(_msg(arbitration_id=0x100, data=bytes(m0[1].data)[:7])) == Reason.BAD_LENGTH
    # bad CRC: one flipped payload bit
    bad = bytearray(m0[1].data)
    bad[5] ^= 0x10
    assert rx.feed(_msg(arbitration_id=m0[1].arbitration_id, data=bad)) == Reason.BAD_CRC
    assert rx.feed(m0[1]) == Reason.ACCEPTED
    # repeated counter: the same frame again
    assert rx.feed(m0[1]) == Reason.REPEATED_COUNTER
    # skipped counter: tick 101 lost, tick 102 arrives; tick 103 is in sequence again
    tx.encode(y, 101)
    m2 = tx.encode(y, 102)[0]
    assert rx.feed(m2) == Reason.SKIPPED_COUNTER
    assert rx.feed(tx.encode(y, 103)[0]) == Reason.ACCEPTED
    # stale tick: older than the expected tick (fresh counter)
    rx.expect(105)
    assert rx.feed(tx.encode(y, 104)[0]) == Reason.STALE_TICK
    # out of range: raw value outside [min|max] with a good CRC (HIL_SYNC's tick is tick12 + 4096 * sync_tick_hi:
    # it cannot be inconsistent any more)
    assert rx.feed(_craft("SENS_X", {"x_ft": 60000.0}, tick12=105)) == Reason.OUT_OF_RANGE
    assert rx.feed(_craft("SENS_Y", {"y_ft": -60000.0}, tick12=107)) == Reason.OUT_OF_RANGE
    counts = rx.counts_dict()
    assert counts == {"accepted": 3, "unknown_id": 3, "bad_frame": 3, "bad_length": 1,
                      "bad_crc": 1, "out_of_range": 2, "stale_tick": 1, "repeated_counter": 1,
                      "skipped_counter": 1, "conflict": 0, "session": 0, "auth": 0}
    assert rx.rejected == 13 and rx.accepted == 3 and rx.count("bad_crc") == 1
    assert rx.count(Reason.STALE_TICK) == 1


def test_stale_against_last_tick_and_tick_wrap():
    tx = Transmitter("sensor")
    rx = firmware_receiver()
    y = np.zeros(14)
    old = tx.encode(y, 4094)[0]
    old = _msg(arbitration_id=old.arbitration_id, data=bytes(old.data))
    for k in range(4095, 4100):  # across the 12-bit wrap, no expect(): last tick is the reference
        assert rx.feed(tx.encode(y, k)[0]) == Reason.ACCEPTED
        assert rx.frame_ticks["sensor"][0] == k
    assert rx.feed(old) == Reason.STALE_TICK


def test_expect_per_group():
    rx = plant_receiver()
    act, st_ = Transmitter("actuator"), Transmitter("status")
    rx.expect(10)
    a10 = act.encode([0] * 5, 10)
    s10 = st_.encode([1, 0, 0, 0, 0], 10)
    assert [rx.feed(m) for m in a10] == [Reason.ACCEPTED] * 3
    rx.expect(11, groups=("actuator",))  # plant moves on; status of tick 10 still draining
    assert [rx.feed(m) for m in s10] == [Reason.ACCEPTED] * 2
    assert rx.feed(act.encode([0] * 5, 10)[0]) == Reason.STALE_TICK
    assert rx.expected == {"actuator": 11, "status": 10, "theta": 10} and rx.expected_tick == 10


def test_sync_reset_clears_sequence_state():
    sync = Transmitter("sync")
    sens = Transmitter("sensor")
    rx = firmware_receiver()
    rx.expect(500)
    assert rx.feed(sync.encode([0, 0, 1], 500)[0]) == Reason.ACCEPTED
    assert rx.feed(sens.encode(np.zeros(14), 500)[0]) == Reason.ACCEPTED
    np.testing.assert_array_equal(rx.values["sync"], [500, 0, 1])
    # the bench restarts at tick 0 with fresh transmitters: a reset sync frame is accepted ...
    sync2, sens2 = Transmitter("sync"), Transmitter("sensor")
    assert rx.feed(sens2.encode(np.zeros(14), 0)[0]) == Reason.STALE_TICK
    assert rx.feed(sync2.encode([0, 1, 1], 0)[0]) == Reason.ACCEPTED
    assert rx.resets == 1 and rx.expected_tick == 0
    # ... and the sensor frames of the new run are accepted again
    sens2.reset()
    assert rx.feed(sens2.encode(np.zeros(14), 0)[0]) == Reason.ACCEPTED


def test_out_arrays_are_used_in_place():
    out = np.zeros(14)
    rx = firmware_receiver(out={"sensor": out})
    for m in Transmitter("sensor").encode(np.arange(14.0) * 0.1, 0):
        rx.feed(m)
    assert rx.values["sensor"] is out
    np.testing.assert_allclose(out, np.arange(14.0) * 0.1, atol=1e-3)
    with pytest.raises(ValueError):
        firmware_receiver(out={"sensor": np.zeros(3)})


def test_drain_reads_bus():
    with can.Bus(interface="virtual", channel="codec-drain", receive_own_messages=False) as a, \
            can.Bus(interface="virtual", channel="codec-drain") as b:
        Transmitter("sensor").send(a, np.ones(14), 7)
        rx = firmware_receiver()
        assert rx.drain(b, timeout=1.0) == 8
        assert rx.complete("sensor", 7)


# ---------------------------------------------------------------------------------------------
def test_fuzz_100k_frames_never_raise_and_all_counted():
    """100 000 random / corrupted frames into one receiver.

    Categories with a deterministic verdict: unknown IDs, wrong lengths, and genuine frames corrupted
    by 1 or 2 flipped bits or by an error confined to one byte (all detected by CRC-8 J1850 at these
    lengths: see test_can_e2e). Fully random payloads on valid IDs pass the CRC with probability 1/256;
    those are only required to be counted, and the CRC pass rate is checked against the binomial law.
    """
    rng = np.random.default_rng(12345)
    prng = random.Random(12345)
    rx = monitor_receiver()
    lays = {lay.frame_id: lay for g in GROUP_FIELDS for lay in group_layouts(g)}
    valid_ids = sorted(lays)
    txs = {g: Transmitter(g) for g in GROUP_FIELDS}
    id_pool = np.setdiff1d(np.arange(0x800), valid_ids)
    frames = []  # (message, category)
    fd_lengths = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64]
    n_unknown, n_len, n_corrupt, n_random = 25_000, 15_000, 40_000, 20_000
    for i in range(n_unknown):
        ext = i % 5 == 0
        aid = int(rng.integers(0, 1 << 29)) if ext else int(rng.choice(id_pool))
        ln = prng.choice(fd_lengths)
        frames.append((_msg(arbitration_id=aid, is_extended_id=ext,
                                   data=rng.bytes(ln), is_fd=ln > 8), "unknown"))
    for _ in range(n_len):
        aid = prng.choice(valid_ids)
        ln = prng.choice([x for x in fd_lengths if x != lays[aid].length])
        frames.append((_msg(arbitration_id=aid, data=rng.bytes(ln)), "len"))
    groups = list(GROUP_FIELDS)
    for i in range(n_corrupt):
        g = groups[i % len(groups)]
        vec = rng.uniform(-1, 1, len(GROUP_FIELDS[g]))
        m = prng.choice(txs[g].encode(vec, prng.randrange(1 << 32)))
        data = bytearray(m.data)
        nbits = 8 * len(data)
        kind = i % 3
        if kind == 0:
            b = prng.randrange(nbits)
            data[b // 8] ^= 1 << (b % 8)
        elif kind == 1:
            b1, b2 = prng.sample(range(nbits), 2)
            data[b1 // 8] ^= 1 << (b1 % 8)
            data[b2 // 8] ^= 1 << (b2 % 8)
        else:
            data[prng.randrange(len(data))] ^= prng.randrange(1, 256)
        frames.append((_msg(arbitration_id=m.arbitration_id, data=data, is_fd=m.is_fd),
                       "corrupt"))
    for _ in range(n_random):
        aid = prng.choice(valid_ids)
        frames.append((_msg(arbitration_id=aid, data=rng.bytes(lays[aid].length)), "random"))
    order = rng.permutation(len(frames))
    outcome = {"unknown": [], "len": [], "corrupt": [], "random": []}
    rx.expect(None)
    for k in order:
        msg, cat = frames[k]
        outcome[cat].append(rx.feed(msg))
    assert sum(len(v) for v in outcome.values()) == 100_000
    assert set(outcome["unknown"]) == {Reason.UNKNOWN_ID}
    assert set(outcome["len"]) == {Reason.BAD_LENGTH}
    assert set(outcome["corrupt"]) == {Reason.BAD_CRC}
    rand = np.array(outcome["random"])
    passed_crc = int(np.sum(rand != Reason.BAD_CRC))
    expected = n_random / 256
    assert abs(passed_crc - expected) < 6 * math.sqrt(expected), passed_crc
    # every frame counted exactly once, and accepted ones are only from the random category
    assert int(rx.counts.sum()) == 100_000
    assert rx.accepted == int(np.sum(rand == Reason.ACCEPTED))
    assert rx.count("unknown_id") == n_unknown and rx.count("bad_length") == n_len
    assert rx.count("bad_crc") == n_corrupt + (n_random - passed_crc)
