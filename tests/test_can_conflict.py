"""A second sender on the bus: conflict detection and the session-bound HIL_SYNC (issue #12, item 3).

The rogue of these tests knows what anyone on the bus knows: the DBC (IDs, data IDs, so valid CRCs) and the
alive counters and ticks it reads off the wire. Its frames must never be used silently: a frame that shows a
second sender is rejected as ``conflict`` (and the firmware node fails safe), a HIL_SYNC of another session as
``session``; the genuine sender's own duplicates and replays keep their old reasons.
"""
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil_bridge.can.codec import Reason, Transmitter, firmware_receiver, plant_receiver
from hil_bridge.links import CanLink

FRAME_SETS = ("classic", "fd")


def _sensors(z_ft=50.0, x_ft=10.0):
    s = np.zeros(14)
    s[0] = 5.0
    s[6], s[8] = x_ft, z_ft
    return s


def _z_index(tx):
    """Index of the frame that carries the depth (SENS_POSE, or SENS_PSI_Z in classic)."""
    return next(i for i, lay in enumerate(tx.layouts) if any(s.name == "z_ft" for s in lay.signals))


def _rogue_sensor_frame(frames, genuine_tx, index, tick, alive_step, z_ft=999.0, x_ft=310.0):
    """The rogue's copy of sensor frame ``index`` for ``tick``: absurd values, alive = genuine's last + step."""
    rogue = Transmitter("sensor", frames=frames)
    rogue.alive[index] = (genuine_tx.alive[index] - 1 + alive_step) & 15   # tx.alive is the next one to send
    return rogue.encode(_sensors(z_ft, x_ft), tick)[index]


@pytest.mark.parametrize("frames", FRAME_SETS)
@pytest.mark.parametrize("alive_step", [0, 1])
def test_second_sender_on_one_id_in_one_tick_is_a_conflict_not_used(frames, alive_step):
    """Same tick, same alive counter (0) or the next one (1), other content: a conflict; the genuine values stay.
    On main the alive_step=1 frame was accepted and its depth 999 ft used."""
    tx = Transmitter("sensor", frames=frames)
    rx = firmware_receiver(frames=frames)
    rx.expect(7)
    for m in tx.encode(_sensors(), 7):
        assert rx.feed(m) == Reason.ACCEPTED
    genuine = rx.values["sensor"].copy()
    idx = _z_index(tx)
    bad = _rogue_sensor_frame(frames, tx, idx, 7, alive_step)
    assert rx.feed(bad) == Reason.CONFLICT
    np.testing.assert_array_equal(rx.values["sensor"], genuine)
    assert rx.conflicts == {"sync": 0, "sensor": 1} and rx.last_conflict == (bad.arbitration_id, 7)
    # the genuine stream goes on undisturbed
    rx.expect(8)
    assert [rx.feed(m) for m in tx.encode(_sensors(51.0), 8)] == [Reason.ACCEPTED] * len(tx.layouts)


@pytest.mark.parametrize("frames", FRAME_SETS)
def test_rogue_first_then_genuine_is_a_conflict(frames):
    """The rogue wins the race for tick k + 1 (alive + 1, in sequence: accepted, nothing can tell yet); the genuine
    frame then repeats that alive counter for that tick with other content: a conflict, counted at once."""
    tx = Transmitter("sensor", frames=frames)
    rx = firmware_receiver(frames=frames)
    for m in tx.encode(_sensors(), 7):
        rx.feed(m)
    idx = _z_index(tx)
    assert rx.feed(_rogue_sensor_frame(frames, tx, idx, 8, 1)) == Reason.ACCEPTED
    results = [rx.feed(m) for m in tx.encode(_sensors(), 8)]
    assert results[idx] == Reason.CONFLICT and rx.conflicts["sensor"] == 1


@pytest.mark.parametrize("frames", FRAME_SETS)
def test_own_duplicates_replays_and_lost_frames_are_not_conflicts(frames):
    tx = Transmitter("sensor", frames=frames)
    rx = firmware_receiver(frames=frames)
    msgs = [bytes(m.data) for m in tx.encode(_sensors(), 10)]
    ids = [lay.frame_id for lay in tx.layouts]
    assert [rx.feed_raw(i, d) for i, d in zip(ids, msgs)] == [Reason.ACCEPTED] * len(ids)
    # the same frame twice (a duplicate on the wire): repeated counter
    assert rx.feed_raw(ids[0], msgs[0]) == Reason.REPEATED_COUNTER
    # the previous tick replayed byte for byte: stale
    for k in range(11, 14):
        prev = [bytes(m.data) for m in tx.encode(_sensors(k), k)]
        assert [rx.feed_raw(i, d) for i, d in zip(ids, prev)] == [Reason.ACCEPTED] * len(ids)
    assert rx.feed_raw(ids[0], prev[0]) == Reason.REPEATED_COUNTER
    rx.expect(14)
    assert rx.feed_raw(ids[0], msgs[0]) == Reason.STALE_TICK
    # 16 frames lost: the alive counter is back where it was, 16 ticks later; not a second sender
    for k in range(14, 30):
        tx.encode(_sensors(k), k)
    rx.expect(30)
    assert rx.feed(tx.encode(_sensors(30), 30)[0]) in (Reason.ACCEPTED, Reason.SKIPPED_COUNTER)
    assert rx.count("conflict") == 0


def test_status_hello_then_status_of_tick_0_is_not_a_conflict():
    """The firmware's start-up hello repeats the status frames of tick 0 (mode BOOT), then sends tick 0's real
    status: status is not a once-per-tick group. A different frame with the same alive counter is a conflict."""
    tx = Transmitter("status", frames="fd")
    rx = plant_receiver(frames="fd")
    for _ in range(3):
        assert rx.feed(tx.encode([0, 0, 0, 0, 0], 0)[0]) == Reason.ACCEPTED
    assert rx.feed(tx.encode([1, 0, 0, 0, 0], 0)[0]) == Reason.ACCEPTED
    rogue = Transmitter("status", frames="fd")
    rogue.alive[0] = (tx.alive[0] - 1) & 15
    assert rx.feed(rogue.encode([2, 0, 0, 0, 0], 0)[0]) == Reason.CONFLICT
    assert rx.conflicts["status"] == 1


sensor_vec = st.lists(st.floats(-40.0, 40.0), min_size=14, max_size=14)


@settings(max_examples=150, deadline=None)
@given(genuine=sensor_vec, rogue=sensor_vec, tick=st.integers(0, 2**31), frames=st.sampled_from(FRAME_SETS),
       which=st.integers(0, 7), alive_step=st.integers(0, 1), rogue_first=st.booleans())
def test_property_a_rogue_copy_of_a_frame_is_never_used_unnoticed(genuine, rogue, tick, frames, which, alive_step,
                                                                  rogue_first):
    """Any rogue frame with the genuine's tick and an alive counter that fits (same or next), whatever its values:
    either it is rejected as a conflict, or (rogue first) the genuine frame is, so the conflict count moves;
    whenever the rogue's frame differs from the genuine one."""
    tx = Transmitter("sensor", frames=frames)
    rx = firmware_receiver(frames=frames)
    for m in tx.encode(np.zeros(14), tick):
        rx.feed(m)
    idx = which % len(tx.layouts)
    r = Transmitter("sensor", frames=frames)
    r.alive[idx] = (tx.alive[idx] - (1 - alive_step if not rogue_first else 0)) & 15
    k = tick if not rogue_first else tick + 1
    bad = bytes(r.encode(rogue, k)[idx].data)
    good = [bytes(m.data) for m in tx.encode(genuine, k)] if rogue_first else None
    fid = tx.layouts[idx].frame_id
    ref = good[idx] if rogue_first else bytes(tx.messages[idx].data)
    if int.from_bytes(bad, "little") >> 12 == int.from_bytes(ref, "little") >> 12:
        return                          # the genuine frame's tick and values: nothing to tell apart
    if rogue_first:
        assert rx.feed_raw(fid, bad) == Reason.ACCEPTED
        assert rx.feed_raw(fid, good[idx]) == Reason.CONFLICT
    else:
        assert rx.feed_raw(fid, bad) == Reason.CONFLICT
    assert rx.count("conflict") == 1


# -- session-bound HIL_SYNC --------------------------------------------------------------------------------------
@pytest.mark.parametrize("frames", FRAME_SETS)
def test_hil_sync_binds_the_first_start_and_rejects_other_sessions(frames):
    plant, rogue = Transmitter("sync", frames=frames), Transmitter("sync", frames=frames)
    assert plant.session != rogue.session and 0 < plant.session < 2 ** 18
    rx = firmware_receiver(frames=frames)
    assert rx.feed(plant.encode([0, 1, 1], 0)[0]) == Reason.ACCEPTED
    assert rx.session == plant.session
    for k in range(1, 5):
        assert rx.feed(plant.encode([k, 0, 1], k)[0]) == Reason.ACCEPTED
    # the rogue's stop, in sequence (alive), one tick ahead: another session
    rogue.alive[0] = plant.alive[0]
    assert rx.feed(rogue.encode([5, 0, 0], 5)[0]) == Reason.SESSION
    assert rx.values["sync"][2] == 1.0              # still running
    # nor can it restart the receiver (a reset of another session)
    assert rx.feed(rogue.encode([0, 1, 1], 0)[0]) == Reason.SESSION and rx.resets == 1
    assert rx.feed(plant.encode([5, 0, 1], 5)[0]) == Reason.ACCEPTED
    # the bound session's own stop is honoured
    assert rx.feed(plant.encode([6, 0, 0], 6)[0]) == Reason.ACCEPTED and rx.values["sync"][2] == 0.0
    assert rx.count("session") == 2


@pytest.mark.parametrize("frames", FRAME_SETS)
def test_a_rogue_sync_before_the_start_does_not_block_the_start(frames):
    """Before any start, a stray HIL_SYNC is accepted by the receiver (the endpoint ignores it: not started); the
    plant's start (reset) that follows is accepted whatever the stray frame's alive counter and tick."""
    plant, rogue = Transmitter("sync", frames=frames), Transmitter("sync", frames=frames)
    rx = firmware_receiver(frames=frames)
    assert rx.feed(rogue.encode([3, 0, 0], 3)[0]) == Reason.ACCEPTED and rx.session is None
    assert rx.feed(plant.encode([0, 1, 1], 0)[0]) == Reason.ACCEPTED and rx.session == plant.session


@pytest.mark.parametrize("frames", FRAME_SETS)
def test_same_session_conflicting_hil_sync_is_a_conflict(frames):
    """A rogue that copies the session id off the wire: its stop for the current tick is a conflict."""
    plant = Transmitter("sync", frames=frames)
    rx = firmware_receiver(frames=frames)
    for k in range(3):
        rx.feed(plant.encode([k, k == 0, 1], k)[0])
    rogue = Transmitter("sync", frames=frames, session=plant.session)
    rogue.alive[0] = (plant.alive[0] - 1) & 15
    assert rx.feed(rogue.encode([2, 0, 0], 2)[0]) == Reason.CONFLICT
    assert rx.values["sync"][2] == 1.0


@pytest.mark.parametrize("frames", FRAME_SETS)
def test_firmware_endpoint_ignores_a_forged_stop_and_counts_a_link_conflict(frames):
    """Over python-can (virtual bus, three clients): a third node's HIL_SYNC stop does not stop the firmware (on
    main it did), and it counts as a link conflict (what the firmware node turns into FAILSAFE)."""
    import can

    ch = f"rogue-{frames}-{time.monotonic_ns()}"
    lk = CanLink.virtual(channel=ch, frames=frames)
    rogue_bus = can.Bus(interface="virtual", channel=ch)
    try:
        fw = lk.firmware
        for k in range(3):
            lk.plant.send_tick(k, _sensors(), reset=k == 0)
            assert fw.wait_sensors(k, time.perf_counter(), 0.5, 0.5)
        assert fw.started and fw.rx.session == lk.plant.session
        rogue = Transmitter("sync", frames=frames)
        rogue.alive[0] = lk.plant.tx_sync.alive[0]
        rogue_bus.send(rogue.encode([3, 0, 0], 3)[0])
        assert not fw.wait_sensors(3, time.perf_counter(), 0.1, 0.1)
        assert not fw.stopped and fw.link_conflicts() == 1 and fw.rx.count("session") == 1
        lk.plant.send_tick(3, _sensors())
        assert fw.wait_sensors(3, time.perf_counter(), 0.5, 0.5) and not fw.stopped
        lk.plant.send_stop(4)
        fw.wait_sensors(4, time.perf_counter(), 0.5, 0.5)
        assert fw.stopped
    finally:
        rogue_bus.shutdown()
        lk.close()


def test_plant_actuator_wait_past_its_deadline_reads_a_bounded_number_of_frames():
    """A sender that keeps the plant's queue full cannot hold ``wait_actuators`` open: past the deadline the
    wait reads at most LATE_FRAMES_MAX frames (what queued while the plant was late), then reports the tick
    missing. 5 000 queued junk frames: the wait reads LATE_FRAMES_MAX of them (unbounded, it read all)."""
    import can

    from hil_bridge.links.endpoint import LATE_FRAMES_MAX

    ch = f"flood-{time.monotonic_ns()}"
    lk = CanLink.virtual(channel=ch)
    rogue_bus = can.Bus(interface="virtual", channel=ch)
    try:
        plant = lk.plant
        for i in range(5000):
            rogue_bus.send(can.Message(arbitration_id=0x7F0, data=bytes([i & 255] * 8), is_extended_id=False))
        time.sleep(0.2)                      # let the virtual bus deliver the flood
        assert not plant.wait_actuators(0, time.perf_counter() - 1.0)
        read = plant.rx.counts_dict()["unknown_id"]
        assert 1 <= read <= LATE_FRAMES_MAX + 1, read
    finally:
        rogue_bus.shutdown()
        lk.close()
