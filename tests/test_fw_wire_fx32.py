"""The fx32 build's wire conversions, integer only: fw_node.c (-DFW_BUILD_FX32) against hil_bridge.can.codec
("fixed") and against exact decimal arithmetic (fractions.Fraction), independent paths.

- a sensor's raw value becomes the word nearest ``raw * 10^-d + offset`` (ties toward +inf, saturated): C ==
  Python (``decode_word`` and the whole Receiver) == the Fraction oracle;
- an actuator word becomes the raw integer nearest ``word * 2^-f`` on the signal's grid, clamped: C frames ==
  Python Transmitter frames (byte for byte) == the oracle; float telemetry: the float32 nearest the word's
  value, clamped to the DBC's limits; status counts: the words of fraction 0;
- the DBC's scalings the fx32 build relies on are decimal (scale 10^-d, integer offset / scale) and the
  generator refuses others.
"""
import ctypes
import pathlib
import shutil
import struct
import subprocess
import tempfile
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_py.fx_words import FX_MAX, FX_MIN, FX_NAN, fx_from_double, fx_to_double
from firmware_py.targets.registry import TARGETS
from firmware_py.vehicle.fx_formats import ACTUATOR_FRAC
from hil_bridge.can.codec import (DBC_PATH, Transmitter, decimal_scaling, decode_word, encode_f32_word, encode_word,
                                  firmware_receiver, group_layouts, wire_real)
from hil_bridge.can.e2e import e2e_crc

C_DIR = pathlib.Path(__file__).resolve().parents[1] / "firmware_py" / "c"
N_TELEM = 66
_LIB = {}


def _lib():
    """The codec part of fw_node.c built for the fx32 build (words in and out), host gcc."""
    if "lib" in _LIB:
        return _LIB["lib"]
    if shutil.which("gcc") is None:
        pytest.skip("gcc not found")
    out = pathlib.Path(tempfile.mkdtemp(prefix="fwn_fx32_")) / "fwn_fx32.so"
    subprocess.run(["gcc", "-O2", "-std=c99", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror", "-DFWN_CODEC_ONLY",
                    "-DFWN_TEST_HARNESS", "-DFW_BUILD_FX32", "-I", str(C_DIR), "-o", str(out),
                    str(C_DIR / "fw_node.c")], check=True, capture_output=True)
    lib = ctypes.CDLL(str(out))
    lib.fwn_test_pack_tx_q.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint32, ctypes.c_int,
                                       ctypes.c_uint32, ctypes.c_void_p]
    lib.fwn_test_rx_feed_q.argtypes = [ctypes.c_uint16, ctypes.c_char_p, ctypes.c_int, ctypes.c_void_p,
                                       ctypes.c_void_p, ctypes.c_void_p]
    _LIB["lib"] = lib
    return lib


def _nearest(x: Fraction) -> int:
    """The integer nearest x, ties toward +inf (the fx_words rounding)."""
    return (x + Fraction(1, 2)).__floor__()


def _oracle_word(raw, s) -> int:
    x = (Fraction(raw) * Fraction(repr(s.scale)) + Fraction(repr(s.offset))) * 2 ** s.word_frac
    return max(FX_MIN, min(FX_MAX, _nearest(x)))


def _oracle_raw(q, s) -> int:
    r = _nearest((Fraction(q, 2 ** s.word_frac) - Fraction(repr(s.offset))) / Fraction(repr(s.scale)))
    return max(s.raw_min, min(s.raw_max, r))


def test_fx_targets_with_a_c_build_convert_fixed():
    """wire_real from the registry: every fixed target whose word length has a C build is 'fixed', others not."""
    c_words = {t.word_bits for t in TARGETS.values() if t.kind == "fixed" and t.native}
    assert c_words == {32}
    kinds = {}
    for t in TARGETS.values():
        if t.kind == "fixed":
            want = "fixed" if t.word_bits in c_words else "double"
        else:
            want = "single" if t.kind == "float" and t.dtype is np.float32 else "double"
        assert wire_real(t) == want, t.name
        kinds.setdefault(want, []).append(t.name)
    assert len(kinds["fixed"]) == 2 and kinds.keys() == {"fixed", "single", "double"}


def test_the_dbc_scalings_are_decimal():
    """Every signal with a word format: scale 10^-d and an integer offset / scale (exactly, from the DBC text);
    a binary or non-integer-offset scaling is refused."""
    seen = 0
    for g in ("sensor", "actuator"):
        for lay in group_layouts(g):
            for s in lay.signals:
                assert s.word_frac is not None and s.dec is not None
                assert Fraction(repr(s.scale)) == Fraction(1, 10 ** s.dec)
                assert Fraction(repr(s.offset)) == s.off_q * Fraction(1, 10 ** s.dec)
                seen += 1
    assert seen == 14 + 5
    z = next(s for lay in group_layouts("sensor") for s in lay.signals if s.name == "z_ft")
    assert (z.dec, z.off_q) == (3, -48000)                        # (0.001, -48): the one offset of the DBC
    assert decimal_scaling(0.5, 0) is None and decimal_scaling(0.001, 0.0005) is None
    assert decimal_scaling(1e-5, 0) == (5, 0) and decimal_scaling(1, 3) == (0, 3)


def _sensor_frame(lay, raws, tick, alive=0):
    raw = ((tick & 0xFFF) << 12) | ((alive & 15) << 8)
    for s, r in zip(lay.signals, raws):
        raw |= (r & s.mask) << s.start
    data = bytearray(raw.to_bytes(lay.length, "little"))
    data[0] = e2e_crc(lay.data_id, data)
    return bytes(data)


_SENSOR_LAYS = group_layouts("sensor")


@st.composite
def _sensor_raws(draw):
    """One raw value per sensor signal, in its raw range, the limits and zero favoured."""
    out = []
    for lay in _SENSOR_LAYS:
        out.append([draw(st.one_of(st.sampled_from((s.raw_min, s.raw_max, 0 if s.raw_min <= 0 <= s.raw_max
                                                    else s.raw_min)), st.integers(s.raw_min, s.raw_max)))
                    for s in lay.signals])
    return out


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(raws=_sensor_raws(), tick=st.integers(0, 4095))
def test_sensor_raw_to_word_c_python_and_exact(raws, tick):
    """The 8 sensor frames of one tick: fw_node.c's words == the Python Receiver's ('fixed') == decode_word ==
    the word nearest the exact decimal value."""
    lib = _lib()
    lib.fwn_test_rx_reset()
    rx = firmware_receiver(real="fixed")
    c_words = np.zeros(14, np.int32)
    sync, counts = np.zeros(4, np.int64), np.zeros(12, np.int64)
    for lay, r in zip(_SENSOR_LAYS, raws):
        data = _sensor_frame(lay, r, tick)
        assert lib.fwn_test_rx_feed_q(lay.frame_id, data, len(data), c_words.ctypes.data, sync.ctypes.data,
                                      counts.ctypes.data) == 0
        assert rx.feed_raw(lay.frame_id, data) == 0
        for s, raw in zip(lay.signals, r):
            q = int(c_words[s.field_index])
            assert q == decode_word(raw, s, s.word_frac) == _oracle_word(raw, s), (s.name, raw)
            assert fx_from_double(float(rx.values["sensor"][s.field_index]), s.word_frac) == q, s.name


_ACT_LAYS = group_layouts("actuator")
_word = st.one_of(st.integers(FX_MIN, FX_MAX), st.sampled_from((FX_NAN, FX_MIN, FX_MAX, 0, 1, -1)),
                  st.integers(-(1 << 20), 1 << 20))


def _c_pack(fi, words, frac, tick, alive=0, rejected=0):
    out = (ctypes.c_uint8 * 64)()
    w = np.ascontiguousarray(words, dtype=np.int32)
    f = None if frac is None else np.ascontiguousarray(frac, dtype=np.int8)
    n = _lib().fwn_test_pack_tx_q(fi, w.ctypes.data, None if f is None else f.ctypes.data, tick, alive, rejected,
                                  out)
    return bytes(out[:n])


def _unpack(lay, data, s):
    raw = (int.from_bytes(data, "little") >> s.start) & s.mask
    return raw - (1 << s.length) if s.signed and raw >> (s.length - 1) else raw


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(words=st.lists(_word, min_size=5, max_size=5), tick=st.integers(0, (1 << 32) - 1))
def test_actuator_word_to_raw_c_python_and_exact(words, tick):
    """ACT_* frames from actuator words: fw_node.c's bytes == the Python Transmitter's ('fixed', given the words'
    values) == encode_word; each raw value the oracle's (FX_NAN: the invalid raw value)."""
    values = [fx_to_double(q, f) for q, f in zip(words, ACTUATOR_FRAC)]
    tx = Transmitter("actuator", frames="classic", real="fixed")
    for fi, (lay, m) in enumerate(zip(_ACT_LAYS, tx.encode(values, tick))):
        c = _c_pack(fi, words, None, tick)
        assert c == bytes(m.data), lay.name
        for s in lay.signals:
            q = words[s.field_index]
            want = (s.invalid_raw if s.invalid_raw is not None else s.raw_max) if q == FX_NAN else _oracle_raw(q, s)
            assert _unpack(lay, c, s) == encode_word(q, s.word_frac, s) == want, (s.name, q)


_THETA_LAYS = group_layouts("theta")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(words=st.lists(_word, min_size=12, max_size=12), fracs=st.lists(st.integers(0, 31), min_size=12, max_size=12),
       mode=st.integers(0, 3), faults=st.integers(0, 255), ovf=st.integers(0, 1 << 22), tick=st.integers(0, 4095))
def test_telemetry_words_c_python_and_exact(words, fracs, mode, faults, ovf, tick):
    """THETA_* (float32 on the wire) and the status frames from telemetry words and fractions: fw_node.c's bytes ==
    the Python Transmitter's ('fixed', given the words' values); each float the float32 nearest the word's value
    (ties to even) clamped to the DBC's limits, computed with integers only (encode_f32_word)."""
    from firmware_py.vehicle import TELEMETRY_INDEX as ti
    idx = [ti[f"{c}_{p}"] for c in ("crs", "dep", "spd") for p in ("h1", "k1", "gp", "track_err")]
    tel = np.zeros(N_TELEM, np.int64)
    frac = np.zeros(N_TELEM, np.int8)
    tel[idx], frac[idx] = words, fracs
    tel[ti["mode"]], tel[ti["faults_active"]], tel[ti["overflow_count"]] = mode, faults, ovf
    from hil_bridge.can.codec import group_layouts as gl
    n_act, n_status = len(_ACT_LAYS), len(gl("status"))
    st_tx = Transmitter("status", frames="classic", real="fixed")
    for k, m in enumerate(st_tx.encode([mode, faults, ovf, 0, tick], tick)):
        assert _c_pack(n_act + k, tel, frac, tick) == bytes(m.data)
    values = [fx_to_double(q, f) for q, f in zip(words, fracs)]
    tx = Transmitter("theta", frames="classic", real="fixed")
    for k, (lay, m) in enumerate(zip(_THETA_LAYS, tx.encode(values, tick))):
        c = _c_pack(n_act + n_status + k, tel, frac, tick)
        assert c == bytes(m.data), lay.name
        for s in lay.signals:
            q, f = words[s.field_index], fracs[s.field_index]
            bits = (int.from_bytes(c, "little") >> s.start) & 0xFFFFFFFF
            assert bits == encode_f32_word(q, f, s)
            if q == FX_NAN:
                assert bits == 0x7FC00000
                continue
            x = min(max(Fraction(q, 2 ** f), Fraction(s.minimum)), Fraction(s.maximum))
            want = struct.unpack("<I", struct.pack("<f", float(x)))[0]     # x's double is exact (|q| < 2^31)
            assert bits == want, (s.name, q, f)


def test_generator_refuses_a_binary_scale(monkeypatch):
    """c_frames stops with the signal's name when a scaled signal's scale is not a decimal 10^-d (its layout's
    decimal scaling None, as decimal_scaling gives for 0.5), and the fixed Transmitter refuses it too."""
    from hil_bridge.can import c_frames
    assert decimal_scaling(2.0 ** -20, 0) is None
    sig = next(s for s in group_layouts("actuator", DBC_PATH, "classic")[0].signals   # the cached layouts
               if s.name == "stern_rudder_rad")
    monkeypatch.setattr(sig, "dec", None)
    with pytest.raises(ValueError, match=r"ACT_RUDDER\.stern_rudder_rad: the fx32 build"):
        c_frames.header_text()
    with pytest.raises(ValueError, match=r"ACT_RUDDER\.stern_rudder_rad: the fixed conversion"):
        Transmitter("actuator", frames="classic", real="fixed")


@settings(max_examples=300, deadline=None)
@given(q=_word, f=st.integers(0, 31))
def test_the_python_nodes_double_boundary_is_lossless(q, f):
    """Why the Python firmware node may keep its float arrays for an fx target: a word's value is a double
    exactly, so fx_from_double gives the word back, and that double's float32 is fx_to_f32_bits of the word (the
    C node's telemetry); the codec's 'fixed' conversions of the values therefore are the words' conversions."""
    from firmware_py.fx_words import fx_to_f32_bits
    v = fx_to_double(q, f)
    if q == FX_NAN:
        assert v != v and fx_from_double(v, f) == FX_NAN
        return
    assert fx_from_double(v, f) == q
    assert struct.unpack("<I", struct.pack("<f", v))[0] == fx_to_f32_bits(q, f)
