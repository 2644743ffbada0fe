"""SecOC-style authenticated frames (``--can-auth``): key file, MAC and freshness, bit flips, replays, the run.

Independent paths: the MAC is recomputed here with ``hashlib``/``hmac.new`` from the DBC's byte positions (not
the codec's helper); the authenticated in-process run is compared with the quantised in-process run bit for bit.
"""
import hashlib
import hmac
import os
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil_bridge.can.codec import (AUTH_FRAMES, GROUP_FIELDS, Reason, Transmitter, firmware_receiver, group_layouts,
                                  load_database, plant_receiver, quantize)
from hil_bridge.can.e2e import e2e_crc
from hil_bridge.can.secoc import SecocContext, load_key

KEY = bytes(range(32))


def _pair(key=KEY):
    """(plant ctx, firmware ctx) after the start-up handshake (hello -> N bound, start -> S bound)."""
    p, f = SecocContext(key, "plant"), SecocContext(key, "firmware")
    prx, frx = plant_receiver(frames=AUTH_FRAMES, auth=p), firmware_receiver(frames=AUTH_FRAMES, auth=f)
    hello = Transmitter("status", frames=AUTH_FRAMES, auth=f)
    assert prx.feed(hello.encode([0, 0, 0, 0, 0], 0)[0]) == Reason.ACCEPTED and p.nonce == f.nonce
    sync = Transmitter("sync", frames=AUTH_FRAMES, auth=p)
    assert frx.feed(sync.encode([0, 1, 1], 0)[0]) == Reason.ACCEPTED and f.session == p.session == frx.session
    return p, f, prx, frx, sync, hello


def _fix_crc(fid, data):
    lay = {lay.frame_id: lay for g in GROUP_FIELDS for lay in group_layouts(g, frames=AUTH_FRAMES)}[fid]
    d = bytearray(data)
    d[0] = e2e_crc(lay.data_id, d)
    return bytes(d)


def test_dbc_secoc_frames_end_with_freshness_and_mac():
    db = load_database()
    for g in GROUP_FIELDS:
        for lay in group_layouts(g, frames=AUTH_FRAMES):
            m = db.get_message_by_frame_id(lay.frame_id)
            sig = {s.name: s for s in m.signals}
            assert m.is_fd and m.length in (24, 32, 48) and lay.auth, m.name
            assert (sig["secoc_mac"].start, sig["secoc_mac"].length) == (8 * m.length - 64, 64)
            assert (sig["secoc_fv"].start, sig["secoc_fv"].length) == (8 * m.length - 96, 32)
        # the same value signals, scaling and vector positions as the fd frames
        def sigs(frames):
            return {s.name: (s.length, s.signed, s.scale, s.offset, s.minimum, s.maximum, s.field_index)
                    for lay in group_layouts(g, frames=frames) for s in lay.signals}
        assert sigs(AUTH_FRAMES) == sigs("fd"), g
    assert db.get_message_by_name("HIL_SYNC_A").get_signal_by_name("session").length == 32


def test_mac_is_truncated_hmac_sha256_over_data_id_session_nonce_and_frame():
    p, f, prx, frx, sync, _ = _pair()
    tx = Transmitter("sensor", frames=AUTH_FRAMES, auth=p)
    for m, lay in zip(tx.encode(np.ones(14), 1), tx.layouts):
        d = bytes(m.data)
        n = len(d) - 8
        ref = hmac.new(KEY, struct.pack("<HII", lay.data_id, p.session, p.nonce) + d[1:n], hashlib.sha256).digest()
        assert d[n:] == ref[:8]
        assert int.from_bytes(d[n - 4:n], "little") == 1          # first frame of the ID
        assert d[0] == e2e_crc(lay.data_id, d)
        assert frx.feed(m) == Reason.ACCEPTED
    np.testing.assert_array_equal(frx.values["sensor"], quantize("sensor", np.ones(14)))


@pytest.mark.parametrize("group", ["sensor", "actuator", "status", "theta"])
def test_round_trip_decodes_like_the_fd_set(group):
    p, f, prx, frx, _, hello = _pair()
    auth_tx, rx = (p, frx) if group == "sensor" else (f, prx)
    tx = hello if group == "status" else Transmitter(group, frames=AUTH_FRAMES, auth=auth_tx)
    rng = np.random.default_rng(3)
    for k in range(1, 40):
        v = rng.uniform(-0.3, 0.3, len(GROUP_FIELDS[group]))
        if group == "status":
            v = np.array([2, 5, 7, 9, k])
        rx.expect(k)
        assert [rx.feed(m) for m in tx.encode(v, k)] == [Reason.ACCEPTED] * len(tx.layouts)
        exp = quantize(group, v)
        if group != "status":
            np.testing.assert_array_equal(rx.values[group], exp)
    assert rx.rejected == 0


frames_and_flip = st.tuples(st.sampled_from(["sync", "sensor", "actuator", "status", "theta"]), st.integers(0, 7),
                            st.integers(0, 8 * 48 - 1), st.booleans())


@settings(max_examples=400, deadline=None)
@given(case=frames_and_flip, values=st.lists(st.floats(-0.3, 0.3), min_size=14, max_size=14),
       extra_flips=st.lists(st.integers(0, 8 * 48 - 1), max_size=3))
def test_property_any_bit_flip_is_rejected_even_with_a_recomputed_crc(case, values, extra_flips):
    """Flip any 1..4 bits of any authenticated frame outside the CRC byte and fix the CRC (a forger who knows the
    data IDs): the MAC rejects it (``auth``); the untouched frame is then still accepted."""
    group, which, bit, fix_crc = case
    p, f, prx, frx, sync, hello = _pair()
    auth_tx, rx = (p, frx) if group in ("sync", "sensor") else (f, prx)
    tx = {"sync": sync, "status": hello}.get(group) or Transmitter(group, frames=AUTH_FRAMES, auth=auth_tx)
    v = np.array(values[:len(GROUP_FIELDS[group])])
    if group == "sync":
        v = np.array([1, 0, 1])
    if group == "status":
        v = np.array([1, 0, 0, 0, 1])
    msgs = tx.encode(v, 1)
    m = msgs[which % len(msgs)]
    good = bytes(m.data)
    d = bytearray(good)
    nbits = 8 * len(d)
    for b in {8 + (bit % (nbits - 8))} | {8 + (b % (nbits - 8)) for b in extra_flips}:
        d[b // 8] ^= 1 << (b % 8)
    bad = _fix_crc(m.arbitration_id, d) if fix_crc else bytes(d)
    acc0 = rx.accepted
    r = rx.feed_raw(m.arbitration_id, bad)
    # with the CRC fixed only the MAC can tell; without, the CRC-8 usually does (a 3- or 4-bit error can pass it)
    assert r in ((Reason.AUTH,) if fix_crc else (Reason.AUTH, Reason.BAD_CRC)), r
    assert rx.accepted == acc0
    assert rx.feed_raw(m.arbitration_id, good) == Reason.ACCEPTED and rx.accepted == acc0 + 1


@settings(max_examples=100, deadline=None)
@given(n=st.integers(1, 20), back=st.integers(0, 19))
def test_property_any_replay_is_rejected(n, back):
    """A frame seen before, re-sent byte for byte (now or after newer ones): not fresh, ``auth``."""
    p, f, prx, frx, _, _ = _pair()
    tx = Transmitter("sensor", frames=AUTH_FRAMES, auth=p)
    seen = []
    for k in range(1, n + 1):
        frx.expect(k)
        for m in tx.encode(np.full(14, 0.01 * k), k):
            seen.append((m.arbitration_id, bytes(m.data)))
            assert frx.feed(m) == Reason.ACCEPTED
    fid, data = seen[-1 - (back % len(seen))]
    frx.expect(None)
    assert frx.feed_raw(fid, data) == Reason.AUTH
    assert frx.count("auth") == 1


def test_frames_of_another_session_boot_or_key_never_verify():
    p, f, prx, frx, _, _ = _pair()
    # a recorded run: same key, another plant session and firmware boot
    p2, f2, _, frx2, sync2, _ = _pair()
    rec = [bytes(m.data) for m in Transmitter("sensor", frames=AUTH_FRAMES, auth=p2).encode(np.zeros(14), 1)]
    ids = [lay.frame_id for lay in group_layouts("sensor", frames=AUTH_FRAMES)]
    assert [frx.feed_raw(i, d) for i, d in zip(ids, rec)] == [Reason.AUTH] * 2
    # its start frame (reset) cannot restart this firmware either
    assert frx.feed(sync2.encode([5, 1, 1], 5)[0]) == Reason.AUTH and frx.resets == 1
    # a hello of another firmware boot (its own nonce, S = 0 as before any session, counters ahead): the plant
    # stays bound to the firmware it started with
    f3 = SecocContext(KEY, "firmware")
    hello3 = Transmitter("status", frames=AUTH_FRAMES, auth=f3)
    for _ in range(5):
        m3 = hello3.encode([0, 0, 0, 0, 0], 0)[0]
    assert prx.feed(m3) == Reason.SESSION and p.nonce == f.nonce
    # another key: nothing verifies
    q = SecocContext(os.urandom(32), "plant")
    q.nonce = f.nonce
    q.session = p.session
    forged = Transmitter("sensor", frames=AUTH_FRAMES, auth=q).encode(np.zeros(14), 1)
    assert [frx.feed(m) for m in forged] == [Reason.AUTH] * 2
    assert frx.accepted == 1


def test_secoc_frames_need_a_key_and_fd():
    with pytest.raises(ValueError, match="key"):
        Transmitter("sensor", frames=AUTH_FRAMES)
    with pytest.raises(ValueError, match="key"):
        firmware_receiver(frames=AUTH_FRAMES)
    from hil_bridge.links.can_link import PlantCanEndpoint
    with pytest.raises(ValueError, match="fd"):
        PlantCanEndpoint(None, frames="classic", auth_key=KEY)


def test_key_file_32_bytes_or_64_hex_digits(tmp_path):
    raw = tmp_path / "raw.key"
    raw.write_bytes(os.urandom(32))
    assert load_key(raw) == raw.read_bytes()
    hx = tmp_path / "hex.key"
    hx.write_text(KEY.hex() + "\n")
    assert load_key(hx) == KEY
    for name, content in (("short", b"x" * 16), ("hex63", KEY.hex()[:-1].encode()), ("long", b"y" * 33),
                          ("nothex", b"g" * 64), ("empty", b"")):
        pth = tmp_path / name
        pth.write_bytes(content)
        with pytest.raises(ValueError, match="--can-auth") as exc:
            load_key(pth)
        assert "\n" not in str(exc.value)
    with pytest.raises(ValueError, match="No such file"):
        load_key(tmp_path / "missing.key")


def test_authenticated_can_link_over_virtual_bus_equals_quantized_inproc_bit_for_bit():
    from hil_bridge.links import CanLink, QuantizedInprocLink
    from hil_bridge.scenarios.missions import run_mission

    _, ref = run_mission("waypoints", duration=20.0, link_obj=QuantizedInprocLink())
    lk = CanLink.virtual(frames="fd", auth_key=KEY)
    try:
        _, run = run_mission("waypoints", duration=20.0, link_obj=lk)
    finally:
        lk.close()
    assert run.ticks == ref.ticks == 201
    for name in ("actuators", "state", "applied", "telemetry"):
        assert np.array_equal(getattr(run, name), getattr(ref, name)), name
    assert run.fresh.all()
    assert lk.firmware.rx.rejected == 0 and lk.plant.rx.rejected == 0
    assert lk.firmware.rx.accepted == 201 * 3 and lk.firmware.auth.session == lk.plant.session


@pytest.mark.parametrize("argv", [
    ["firmware", "--can-auth", "{missing}"],
    ["plant", "--can-auth", "{short}"],
    ["plant", "--can-auth", "{good}", "--can-frames", "classic"],
    ["mission", "waypoints", "--link", "can", "--can-auth", "{short}", "--mavlink", "none"],
    ["mission", "waypoints", "--can-auth", "{good}"],
    ["mission", "waypoints", "--link", "mavlink", "--can-auth", "{good}"],
])
def test_cli_bad_can_auth_is_one_line_exit_2(argv, tmp_path, capsys, monkeypatch):
    from hil_bridge import cli

    for key in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG"):
        monkeypatch.delenv(key, raising=False)
    short = tmp_path / "short.key"
    short.write_bytes(b"0123456789")
    good = tmp_path / "good.key"
    good.write_text(KEY.hex())
    args = [a.format(missing=tmp_path / "nope.key", short=short, good=good) for a in argv]
    assert cli.main([*args, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hopfield-auv: error: "), err
    assert "--can-auth" in err[0]
