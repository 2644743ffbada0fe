"""The C firmware node (firmware_py/c/fw_node.c) against the Python codec, framing and bus: independent paths.

- dbc_frames.h is current (generated from the DBC by hil_bridge/can/c_frames.py);
- every frame the C packs equals hil_bridge.can.codec's bytes (both conversions: f64 and the f32 build's);
- the C receiver decodes the Python plant's frames to the values (and reasons) of codec.Receiver;
- the serial framing: CRC check value, C deframer == Python Deframer on random / corrupted streams (hypothesis);
- fw_node.c cross-compiles for the M4F f32 build with -Wdouble-promotion -Werror and no __aeabi_d*, and for the M3.
"""
import ctypes
import pathlib
import shutil
import subprocess

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hil_bridge.can import c_frames
from hil_bridge.can.codec import Transmitter, _f32r, firmware_receiver
from hil_bridge.links.serial_bus import Deframer, crc16_ccitt, pack_frame

C_DIR = pathlib.Path(__file__).resolve().parents[1] / "firmware_py" / "c"
ARM_MISSING = "apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"
N_TELEM = 66
_LIBS = {}


def _harness(real):
    """The codec part of fw_node.c as a shared object (FWN_CODEC_ONLY + FWN_TEST_HARNESS), f64 or f32 build."""
    if real in _LIBS:
        return _LIBS[real]
    if shutil.which("gcc") is None:
        pytest.skip("gcc not found")
    import tempfile
    out = pathlib.Path(tempfile.mkdtemp(prefix="fwn_")) / f"fwn_{real}.so"
    flags = ["-DFW_BUILD_F32", "-Wdouble-promotion"] if real == "single" else []
    subprocess.run(["gcc", "-O2", "-std=c99", "-ffp-contract=off", "-fPIC", "-shared", "-Wall", "-Werror",
                    "-DFWN_CODEC_ONLY", "-DFWN_TEST_HARNESS", *flags, "-I", str(C_DIR), "-o", str(out),
                    str(C_DIR / "fw_node.c")], check=True, capture_output=True)
    lib = ctypes.CDLL(str(out))
    lib.fwn_test_pack_tx.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_uint32, ctypes.c_int, ctypes.c_uint32,
                                     ctypes.c_void_p]
    lib.fwn_test_rx_feed.argtypes = [ctypes.c_uint16, ctypes.c_char_p, ctypes.c_int, ctypes.c_void_p,
                                     ctypes.c_void_p, ctypes.c_void_p]
    lib.fwn_test_stream.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
    lib.fr_crc16.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_uint16]
    lib.fr_crc16.restype = ctypes.c_uint16
    _LIBS[real] = lib
    return lib


def test_dbc_frames_header_is_current():
    committed = c_frames.HEADER.read_text()
    assert committed == c_frames.header_text(), (
        f"firmware_py/c/dbc_frames.h is stale (the DBC changed): regenerate it with `{c_frames.REGENERATE}`")
    assert "GENERATED" in committed.splitlines()[0]


def test_crc16_check_value_both_ends():
    assert crc16_ccitt(b"123456789") == 0x29B1
    assert _harness("double").fr_crc16(b"123456789", 9, 0xFFFF) == 0x29B1


_TX_GROUPS = ("actuator", "status", "theta")
_real = st.floats(allow_nan=True, allow_infinity=True, width=64)
_act = st.one_of(st.floats(-0.6, 0.6), st.floats(-1e3, 1e3), _real)


def _c_pack(lib, frame, vec, tick, alive, rejected):
    out = (ctypes.c_uint8 * 64)()
    v = np.ascontiguousarray(vec, dtype=np.float64)
    n = lib.fwn_test_pack_tx(frame, v.ctypes.data, tick, alive, rejected, out)
    return bytes(out[:n])


@pytest.mark.parametrize("real", ["double", "single"])
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(act=st.lists(_act, min_size=5, max_size=5), theta=st.lists(_real, min_size=12, max_size=12),
       mode=st.integers(0, 15), faults=st.integers(0, 1 << 20), ovf=st.integers(0, 1 << 22),
       rejected=st.integers(0, (1 << 21)), tick=st.integers(0, (1 << 32) - 1), alive=st.integers(0, 15))
def test_c_packs_every_tx_frame_like_codec(real, act, theta, mode, faults, ovf, rejected, tick, alive):
    """Every frame the C sends (ACT_*, FW_STATUS, FW_COUNTERS, THETA_*) is codec.Transmitter's, byte for byte."""
    from firmware_py.vehicle import TELEMETRY_INDEX as ti
    lib = _harness(real)
    tel = np.zeros(N_TELEM)
    tel[ti["mode"]], tel[ti["faults_active"]], tel[ti["overflow_count"]] = mode, faults, ovf
    idx = [ti[f"{c}_{p}"] for c in ("crs", "dep", "spd") for p in ("h1", "k1", "gp", "track_err")]
    if real == "single":   # the f32 build's vectors are float32 (FW_REAL): beyond its range, +-inf
        act, theta = [_f32r(a) for a in act], [_f32r(a) for a in theta]
    tel[idx] = theta
    fi = 0
    for g in _TX_GROUPS:
        tx = Transmitter(g, frames="classic", real=real)
        tx.alive = [alive] * len(tx.layouts)
        if g == "actuator":
            values = act
            vec = np.zeros(N_TELEM)
            vec[:5] = act
        elif g == "status":
            values, vec = [mode, faults & 0xFFFF, ovf, rejected, tick], tel
        else:
            values, vec = theta, tel
        for m in tx.encode(values, tick):
            assert _c_pack(lib, fi, vec, tick, alive, rejected) == bytes(m.data), (g, m.arbitration_id)
            fi += 1


def _c_feed(lib, fid, data, sens):
    sync = np.zeros(4, np.int64)
    counts = np.zeros(12, np.int64)
    r = lib.fwn_test_rx_feed(fid, bytes(data), len(data), sens.ctypes.data, sync.ctypes.data, counts.ctypes.data)
    return r, sync, counts


_sens = st.one_of(st.floats(-60, 60), st.floats(-5.5, 5.5), st.floats(-4, 4), st.floats(-60000, 60000), _real)


@pytest.mark.parametrize("real", ["double", "single"])
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ticks=st.lists(st.lists(_sens, min_size=14, max_size=14), min_size=1, max_size=4),
       session=st.integers(0, (1 << 18) - 1), drop=st.sets(st.integers(0, 40), max_size=3),
       flip=st.sets(st.integers(0, 40), max_size=3))
def test_c_decodes_python_frames_like_receiver(real, ticks, session, drop, flip):
    """The plant's frames (with frames dropped and bits flipped): the C receiver gives codec.Receiver's verdict for
    every frame, the same counts by reason and the same decoded sensors."""
    lib = _harness(real)
    lib.fwn_test_rx_reset()
    py = firmware_receiver(frames="classic", real=real)
    tx_sync = Transmitter("sync", frames="classic", session=session)
    tx_sens = Transmitter("sensor", frames="classic")
    sens_c = np.zeros(14)
    py.values["sensor"][:] = 0.0
    i = 0
    for k, vec in enumerate(ticks):
        msgs = [(m.arbitration_id, bytes(m.data)) for m in tx_sync.encode([k, 1.0 if k == 0 else 0.0, 1.0], k)]
        msgs += [(m.arbitration_id, bytes(m.data)) for m in tx_sens.encode(vec, k)]
        py.expect(k, groups=("sensor",))
        lib_expect = k
        for fid, data in msgs:
            i += 1
            if i in drop:
                continue
            if i in flip:
                b = bytearray(data)
                b[3 + i % 5] ^= 1 << (i % 8)
                data = bytes(b)
            r_py = py.feed_raw(fid, data)
            r_c, sync, counts = _c_feed(lib, fid, data, sens_c)
            assert r_c == int(r_py), (k, hex(fid))
        assert np.array_equal(counts, py.counts)
        assert np.array_equal(sens_c, py.values["sensor"], equal_nan=True)
        del lib_expect


def _stream(frames_and_garbage):
    out = bytearray()
    for item in frames_and_garbage:
        out += item
    return bytes(out)


_frame = st.builds(lambda fid, data, fd: pack_frame(fid, data, fd), st.integers(0, 0x7FF),
                   st.binary(min_size=0, max_size=64), st.booleans())
_chunk = st.one_of(_frame, st.binary(max_size=20), st.sampled_from([b"\xa5", b"\xa5\x5a", b"\xa5\x5a\xff"]))


def _c_stream(data):
    lib = _harness("double")
    counts = np.zeros(16, np.int64)
    ids = np.zeros(4096, np.uint16)
    n = lib.fwn_test_stream(data, len(data), counts.ctypes.data, ids.ctypes.data, len(ids))
    return counts, [int(x) for x in ids[:min(n, len(ids))]]


@settings(max_examples=80, deadline=None)
@given(chunks=st.lists(_chunk, max_size=30), cuts=st.lists(st.integers(0, 2000), max_size=5))
def test_deframers_agree_on_any_stream(chunks, cuts):
    """Random frames and garbage, fed in random pieces: the C and Python deframers find the same frames and count
    the same bad CRCs, bad lengths and skipped bytes; the C never crashes (and counts each frame it rejects)."""
    data = _stream(chunks)
    counts, ids = _c_stream(data)
    d = Deframer()
    got = []
    pos = 0
    for c in sorted(cuts) + [len(data)]:
        got += d.feed(data[pos:max(pos, c)])
        pos = max(pos, c)
    assert [g[0] | (0x8000 if g[1] else 0) for g in got] == ids
    assert list(counts[:4]) == [d.frames, d.bad_crc, d.bad_length, d.skipped_bytes]
    # every good frame went to the receiver and got exactly one verdict
    assert int(counts[4:].sum()) == d.frames


@settings(max_examples=50, deadline=None)
@given(n=st.integers(1, 30), bad=st.sets(st.integers(0, 29)), garbage=st.binary(max_size=40))
def test_every_corrupted_frame_is_counted_and_the_line_resyncs(n, bad, garbage):
    """Good frames, some with one byte of DATA/CRC flipped, garbage in front: each flipped frame is one bad_crc,
    every other frame is received (resynchronized after the garbage and after each bad frame)."""
    garbage = garbage.replace(b"\xa5", b"\x00")       # garbage without a sync byte
    frames = []
    for i in range(n):
        f = bytearray(pack_frame(0x100 + i % 8, bytes(range(i % 9)), False))
        if i in bad:
            f[5 + (i * 7) % (len(f) - 5)] ^= 0x40            # a data or CRC byte
        frames.append(bytes(f))
    counts, ids = _c_stream(garbage + b"".join(frames))
    n_bad = len([i for i in bad if i < n])
    assert counts[1] == n_bad and counts[0] == n - n_bad and counts[3] == len(garbage)


def _arm_build(args, build, tmp_path):
    """fw_node.c alone (the repo's headers only, no image) cross-compiled with -DFW_BUILD_<build>; its nm."""
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip(ARM_MISSING)
    obj = tmp_path / "fw_node.o"
    r = subprocess.run(["arm-none-eabi-gcc", *args, "-O2", "-std=c99", "-ffp-contract=off", "-Wall", "-Wextra",
                        "-Werror", f"-DFW_BUILD_{build}", "-DFW_TICKS_PLANNED=3001", "-DFW_STATUS_EVERY=1",
                        "-DFW_THETA_EVERY=10", "-I", str(C_DIR), "-c", str(C_DIR / "fw_node.c"), "-o", str(obj)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return subprocess.run(["arm-none-eabi-nm", str(obj)], capture_output=True, text=True, check=True).stdout


def test_node_cross_builds_single_precision_only_for_m4f(tmp_path):
    """The f32 node compiles for the M4F with -Wdouble-promotion -Werror and calls no soft-double helper."""
    nm = _arm_build(["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-Wdouble-promotion"],
                    "F32", tmp_path)
    assert "fw_node_run" in nm
    assert "__aeabi_d" not in nm, [ln for ln in nm.splitlines() if "__aeabi_d" in ln]


def test_node_cross_builds_for_m3(tmp_path):
    """The fx32 node (integer-only conversions) compiles for the Cortex-M3 with no float or double helper."""
    import re
    nm = _arm_build(["-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft"], "FX32", tmp_path)
    assert "fw_node_run" in nm and "malloc" not in nm and "printf" not in nm
    helpers = [ln.split()[-1] for ln in nm.splitlines() if ln.split()[0] == "U"
               and re.fullmatch(r"__aeabi_(d\w+|f\w+|[uil]\w*2[df])|__\w+[sd]f\d?", ln.split()[-1])]
    assert not helpers, helpers
