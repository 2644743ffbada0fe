"""Encode bench vectors into E2E-protected CAN frames and verify/decode frames back into arrays.

The frame definitions come from ``auv_hil.dbc`` (found next to this module). At load time every message
is turned into a :class:`FrameLayout`: start bit, length, signedness, scale, offset and the raw integer
limits of each signal, all read from the cantools database. Packing then works on one Python integer
per frame (every signal is Intel/little-endian, so a signal is ``(raw & mask) << start``), which is
about ten times cheaper than ``cantools.Message.encode``; ``tests/test_can_codec.py`` checks bit for bit
against cantools on random values.

Vectors (float64, this order)
-----------------------------
``sensor`` (plant -> firmware, 8 frames SENS_*, 20 ms)
    u_fps, v_fps, w_fps, p_rps, q_rps, r_rps, x_ft, y_ft, z_ft (depth, down positive), phi_rad,
    theta_rad, psi_rad (sent wrapped to +-pi), zdot_fps (depth rate), psidot_rps (course rate).
``actuator`` (firmware -> plant, 3 frames ACT_*, 20 ms)
    stern_rudder_rad, bow_rudder_rad, stern_planes_rad, bow_planes_rad (+-0.4 rad), shaft_rpm (0..800 on
    the wire; the vehicle's limit 110..750 is the firmware's and the plant's business).
``status`` (firmware -> plant, FW_STATUS + FW_COUNTERS, 100 ms)
    mode (:class:`Mode`), fault_bits (16 bits), overflow_count, rejected_count (20 bits, saturating),
    tick (full 32-bit firmware tick; the encoder takes it from its ``tick`` argument).
``theta`` (firmware -> plant, 3 CAN FD frames THETA_*, 100 ms, float32)
    course_h1, course_k1, course_gp, course_track_err, depth_h1, ... , surge_track_err.
``sync`` (plant -> firmware, HIL_SYNC, 20 ms)
    tick (full 32-bit; taken from the ``tick`` argument when encoding), reset (0/1), run (0/1).

Frame sets (``frames=``, :data:`FRAME_SETS`): ``classic`` is the list above (8-byte frames, THETA_* excepted);
``fd`` carries the same signals with the same scaling in CAN FD frames of at most 24 bytes (SENS_MOTION and
SENS_POSE 24 bytes, ACT_ALL 16, FW_STATE 16; HIL_SYNC and THETA_* as in classic): a value decodes identically in
both, 5.3 frames per tick instead of 14.3 at Ts 0.1. 24 bytes is the longest frame whose every 2-bit error the
CRC-8 still detects (its polynomial has period 255). Transmitter and receiver of a run use the same set.

Resolution (half a step is the largest quantisation error): velocities and depth rate 1e-4 ft/s,
angular and course rates 1e-5 rad/s, angles 1e-5 rad, depth 1e-3 ft, x/y 1e-3 ft, surfaces 1e-6 rad,
shaft 1e-3 rpm; theta float32 (relative 6e-8). Rounding is Python ``round`` (ties to even), as cantools.

Transmit side: the Euler angles are wrapped to [-pi, pi] (``math.remainder``); finite values beyond the DBC [min|max] are saturated to it (counted in
``Transmitter.saturated``); a non-finite value is sent as the reserved invalid raw value (most negative
for signed, all ones for unsigned, NaN for float32), counted in ``Transmitter.non_finite``, so the
receiver rejects the frame instead of using a NaN.

Receive side: :class:`Receiver` verifies, in this order, and counts the first failing reason:
``unknown_id``, ``bad_frame`` (remote/error frame or unreadable data), ``bad_length``, ``bad_crc``,
``auth`` (``secoc`` frames: MAC wrong or freshness counter not newer), ``session`` (HIL_SYNC of another plant
session once one is bound, or FW_STATE_A of another firmware boot), ``conflict`` (a second sender on the ID:
a different frame with the same alive counter within 16 ticks, or a different frame of the same tick on a
once-per-tick ID, sync/sensor/actuator), ``out_of_range`` (raw value outside [min|max], non-finite float), ``stale_tick``
(frame tick older than the expected tick or than the last accepted tick of that ID),
``repeated_counter``, ``skipped_counter``. Only accepted frames touch the output arrays. ``feed`` never
raises. After ``bad_crc`` or ``stale_tick`` the sequence state is untouched; after ``out_of_range`` or
``skipped_counter`` (authentic frames) it moves on, so the next in-sequence frame is accepted again.
A HIL_SYNC frame with ``reset = 1`` and a good CRC is accepted without counter/tick checks and clears
the sequence state of every frame ID (expected tick := sync tick); the first one binds :attr:`Receiver.session`.

Frame set ``secoc`` (:data:`AUTH_FRAMES`, ``--can-auth``): the fd frames with a freshness counter and a MAC
(:mod:`hil_bridge.can.secoc`); Transmitter and Receiver then need a :class:`~hil_bridge.can.secoc.SecocContext`.
Measured on the loaded 2-core machine: encode 20-28 us per frame instead of 8-13 us (the CRC over 48 bytes
and the HMAC), verify + decode 32 us instead of 26 us.

Hot-path cost per frame (``python -m hil_bridge.can.bench``, 2-core machine, under load): encode
about 3-5 us, verify + decode about 5-7 us; cantools' encode alone about 11 us.
"""

from __future__ import annotations

import enum
import functools
import hmac
import math
import struct
from pathlib import Path

import can
import cantools
import numpy as np

from firmware_py.fx_words import FX_NAN, fx_div, fx_from_double, fx_sat, fx_to_double
from firmware_py.vehicle.fx_formats import ACTUATOR_FRAC, SENSOR_FRAC
from firmware_py.vehicle.layout import ACTUATOR_FIELDS, SENSOR_FIELDS, Mode   # the firmware's vectors and modes

from .e2e import ALIVE_MOD, TICK_BITS, TICK_MOD, e2e_crc, tick_delta

__all__ = [
    "DBC_PATH",
    "FRAME_SETS",
    "AUTH_FRAMES",
    "ONCE_PER_TICK",
    "check_frames",
    "Mode",
    "Reason",
    "REASONS",
    "SENSOR_FIELDS",
    "ACTUATOR_FIELDS",
    "STATUS_FIELDS",
    "THETA_FIELDS",
    "SYNC_FIELDS",
    "CHANNELS",
    "GROUP_FIELDS",
    "FIRMWARE_RX_GROUPS",
    "PLANT_RX_GROUPS",
    "load_database",
    "SignalLayout",
    "FrameLayout",
    "frame_layouts",
    "group_layouts",
    "Transmitter",
    "Receiver",
    "firmware_receiver",
    "plant_receiver",
    "monitor_receiver",
    "quantize",
    "WIRE_REALS",
    "wire_real",
    "decode_word",
    "encode_word",
    "encode_f32_word",
    "decimal_scaling",
]

DBC_PATH = Path(__file__).with_name("auv_hil.dbc")


class Reason(enum.IntEnum):
    """Outcome of :meth:`Receiver.feed`; index into :attr:`Receiver.counts`."""

    ACCEPTED = 0
    UNKNOWN_ID = 1
    BAD_FRAME = 2
    BAD_LENGTH = 3
    BAD_CRC = 4
    OUT_OF_RANGE = 5
    STALE_TICK = 6
    REPEATED_COUNTER = 7
    SKIPPED_COUNTER = 8
    CONFLICT = 9
    SESSION = 10
    AUTH = 11


REASONS = tuple(r.name.lower() for r in Reason)

STATUS_FIELDS = ("mode", "fault_bits", "overflow_count", "rejected_count", "tick")
CHANNELS = ("course", "depth", "surge")
THETA_FIELDS = tuple(f"{c}_{p}" for c in CHANNELS for p in ("h1", "k1", "gp", "track_err"))
SYNC_FIELDS = ("tick", "reset", "run")

# field -> (message name, signal name); the signal names are the DBC's, the order is the interface's.
_GROUP_MAP = {
    "sync": {"tick": ("HIL_SYNC", "sync_tick_hi"), "reset": ("HIL_SYNC", "sync_reset"),
             "run": ("HIL_SYNC", "sync_run")},
    "sensor": {f: (m, f) for m, fs in (
        ("SENS_UV", ("u_fps", "v_fps")), ("SENS_W_ZDOT", ("w_fps", "zdot_fps")),
        ("SENS_PQ", ("p_rps", "q_rps")), ("SENS_R_PSIDOT", ("r_rps", "psidot_rps")),
        ("SENS_PHI_THETA", ("phi_rad", "theta_rad")), ("SENS_PSI_Z", ("psi_rad", "z_ft")),
        ("SENS_X", ("x_ft",)), ("SENS_Y", ("y_ft",))) for f in fs},
    "actuator": {f: (m, f) for m, fs in (
        ("ACT_RUDDER", ("stern_rudder_rad", "bow_rudder_rad")),
        ("ACT_PLANES", ("stern_planes_rad", "bow_planes_rad")),
        ("ACT_SHAFT", ("shaft_rpm",))) for f in fs},
    "status": {"mode": ("FW_STATUS", "fw_mode"), "fault_bits": ("FW_STATUS", "fw_fault_bits"),
               "rejected_count": ("FW_STATUS", "fw_rejected_count"),
               "overflow_count": ("FW_COUNTERS", "fw_overflow_count"),
               "tick": ("FW_COUNTERS", "fw_tick_hi")},
    "theta": {f"{c}_{p}": (f"THETA_{c.upper()}", p)
              for c in CHANNELS for p in ("h1", "k1", "gp", "track_err")},
}
# the fd frame set: the same signals (names, scaling) packed into one CAN FD frame per group
_GROUP_MAP_FD = dict(_GROUP_MAP,
                     sensor={f: ("SENS_MOTION" if f.endswith(("_fps", "_rps")) else "SENS_POSE", f)
                             for f in SENSOR_FIELDS},
                     actuator={f: ("ACT_ALL", f) for f in ACTUATOR_FIELDS},
                     status={f: ("FW_STATE", sig) for f, (_, sig) in _GROUP_MAP["status"].items()})
# the secoc frame set (--can-auth): the fd frames with a freshness counter and a truncated MAC (``*_A`` messages)
_GROUP_MAP_SECOC = {g: {f: (f"{m}_A", sig) for f, (m, sig) in fm.items()} for g, fm in _GROUP_MAP_FD.items()}
#: frame sets: ``classic`` (8-byte frames; THETA_* excepted) and ``fd`` (one CAN FD frame per group)
FRAME_SETS = ("classic", "fd")
#: the authenticated frame set (SecOC style, :mod:`hil_bridge.can.secoc`): the nodes use it with ``--can-auth``
AUTH_FRAMES = "secoc"
_GROUP_MAPS = {"classic": _GROUP_MAP, "fd": _GROUP_MAP_FD, AUTH_FRAMES: _GROUP_MAP_SECOC}
#: groups sent exactly once per tick per frame ID: a second, different frame of one tick is a conflict
#: (status and theta are not: the firmware's start-up hello repeats the status frames of tick 0)
ONCE_PER_TICK = frozenset(("sync", "sensor", "actuator"))
GROUP_FIELDS = {"sync": SYNC_FIELDS, "sensor": SENSOR_FIELDS, "actuator": ACTUATOR_FIELDS,
                "status": STATUS_FIELDS, "theta": THETA_FIELDS}
FIRMWARE_RX_GROUPS = ("sync", "sensor")
PLANT_RX_GROUPS = ("actuator", "status", "theta")

#: the fx32 build's word formats of the groups it converts integer-only (fixed: sensors in, actuators out)
_WORD_FRAC = {"sensor": SENSOR_FRAC, "actuator": ACTUATOR_FRAC}
_HEADER = ("crc8", "alive", "tick12")
# link-level signals, not vector fields: the plant's session id (HIL_SYNC*), the firmware's boot nonce
# (FW_STATE_A), the SecOC freshness counter and MAC (*_A)
_EXTRA = ("session", "fw_nonce", "secoc_fv", "secoc_mac")
_KIND_INT, _KIND_FLOAT, _KIND_TICK_FULL, _KIND_TICK_HI = range(4)
# sync_tick_hi makes the frame's full tick (hi * 4096 + tick12); fw_tick_hi is a value only
_SPECIAL_KIND = {"sync_tick_hi": _KIND_TICK_FULL, "fw_tick_hi": _KIND_TICK_HI}
_ANGLES = frozenset(("phi_rad", "theta_rad", "psi_rad"))  # wrapped to [-pi, pi] before encoding
_TAU = 2.0 * math.pi
_F32 = struct.Struct("<f")
_U32 = struct.Struct("<I")
_NAN32_BITS = 0x7FC00000


@functools.lru_cache(maxsize=4)
def load_database(path=DBC_PATH):
    """Load (once) the cantools database of the bench.

    Parameters
    ----------
    path : str or pathlib.Path, optional
        DBC file; default ``auv_hil.dbc`` beside this module.

    Returns
    -------
    cantools.database.can.Database
    """
    return cantools.database.load_file(str(path), strict=True)


def _f32(x):
    return _F32.unpack(_F32.pack(x))[0]


#: the firmware-side conversions of the physical values: ``double`` (the f64, analog and the fixed-point targets
#: of a word length without a C build), ``single`` (float32 operations only, as the f32 C build: ``value =
#: (float)raw * scale + offset``, ``raw = round_half_even((float)value - offset) / scale)`` in float32, every
#: operation rounded to float32) and ``fixed`` (integer only, as the fx32 C build: a sensor's raw value straight
#: into its word, an actuator's word straight into its raw value, :func:`decode_word` / :func:`encode_word`;
#: the arrays of the Python API hold the words' values, exact, so ``fx_from_double`` gives the words back)
WIRE_REALS = ("double", "single", "fixed")


def wire_real(target) -> str:
    """The firmware-side conversion of a registry target: ``single`` for a float32 float target (its C build computes
    in single precision only: ``firmware_py/c/fw_node.c`` with FW_BUILD_F32), ``fixed`` for a fixed-point target
    whose word length has a C build in the registry (integer only: fw_node.c with FW_BUILD_FX32), else ``double``."""
    if target.kind == "float" and target.dtype is np.float32:
        return "single"
    if target.kind == "fixed":
        from firmware_py.targets.registry import TARGETS
        if any(t.native and t.kind == "fixed" and t.word_bits == target.word_bits for t in TARGETS.values()):
            return "fixed"
    return "double"


def decimal_scaling(scale, offset):
    """``(d, o)`` of a scaled integer signal whose scale is the decimal ``10**-d`` (0 <= d <= 9) and whose
    offset / scale is the integer ``o`` (the integer-only conversions of the fx32 build); None otherwise. From the
    DBC's decimal text (``repr`` of the parsed value), exactly."""
    from fractions import Fraction
    sc, off = Fraction(repr(float(scale))), Fraction(repr(float(offset)))
    for d in range(10):
        if sc == Fraction(1, 10 ** d):
            o = off * 10 ** d
            return (d, int(o)) if o.denominator == 1 else None
    return None


def decode_word(r, s, f):
    """The word of fraction ``f`` nearest ``r * 10**-d + offset`` of a raw value (integer only, ties toward
    +inf): ``fx_sat(fx_div((r + o) * 2**f, 10**d))`` (``fw_node.c`` ``decode_word``)."""
    return fx_sat(fx_div((r + s.off_q) * (1 << f), 10 ** s.dec))


def encode_word(q, f, s):
    """The raw value of word ``q`` (fraction ``f``): ``fx_div(q * 10**d, 2**f) - o`` clamped to the raw limits;
    FX_NAN: the invalid raw value, else raw_max (``fw_node.c`` ``encode_word``)."""
    if q == FX_NAN:
        return s.invalid_raw if s.invalid_raw is not None else s.raw_max
    r = fx_div(q * 10 ** s.dec, 1 << f) - s.off_q
    return s.raw_min if r < s.raw_min else s.raw_max if r > s.raw_max else r


def _f32_key(bits):
    """An integer ordered as the float32 of ``bits`` (sign-magnitude to two's complement)."""
    return -(bits & 0x7FFFFFFF) if bits & 0x80000000 else bits


def encode_f32_word(q, f, s):
    """The float32 bits of word ``q`` (fraction ``f``) clamped to the signal's [min|max] (integer only:
    ``fx_to_f32_bits`` then a comparison of the bits); FX_NAN: the quiet NaN."""
    from firmware_py.fx_words import fx_to_f32_bits
    if q == FX_NAN:
        return _NAN32_BITS
    b = fx_to_f32_bits(q, f)
    if _f32_key(b) < _f32_key(s.min_bits):
        return s.min_bits
    if _f32_key(b) > _f32_key(s.max_bits):
        return s.max_bits
    return b


def _f32r(x):
    """float32 rounding of a double as C's ``(float)x`` (beyond the float32 range: +-inf, not an error)."""
    try:
        return _F32.unpack(_F32.pack(x))[0]
    except OverflowError:
        return math.copysign(math.inf, x)


def _raw_f32(v, s):
    """The f32 build's raw value of a finite float32 ``v``: (v - offset) / scale in float32, saturated to the
    raw limits, then rounded half to even (``fw_node.c`` ``encode_int``)."""
    t = _f32r(_f32r(v - s.offset_f) / s.scale_f)
    if t <= s.raw_min:
        return s.raw_min
    if t >= s.raw_max:
        return s.raw_max
    return round(t)


def _decode_f32(r, s):
    """(float)r * scale + offset in float32 (each operation rounded to float32; exact emulation in double: a
    float32 product is exact in double, and double rounding of +, * is innocuous at 53 >= 2 * 24 + 2 bits)."""
    return _f32(_f32(_f32(float(r)) * s.scale_f) + s.offset_f)




class SignalLayout:
    """Bit position, scaling and raw limits of one payload signal, read from the DBC.

    Attributes ``raw_min``/``raw_max`` are the integer raw limits that correspond to the DBC
    ``[min|max]`` (exact integer comparisons avoid cantools' float-at-the-limit trouble);
    ``invalid_raw`` is the value sent for a non-finite input.
    """

    __slots__ = ("name", "start", "length", "signed", "is_float", "scale", "offset", "minimum",
                 "maximum", "raw_min", "raw_max", "invalid_raw", "mask", "kind", "field_index",
                 "unit", "wrap", "scale_f", "offset_f", "dec", "off_q", "min_bits", "max_bits", "word_frac")

    def __init__(self, sig):
        if sig.byte_order != "little_endian":
            raise ValueError(f"signal {sig.name}: only Intel byte order is supported")
        self.name = sig.name
        self.start = sig.start
        self.length = sig.length
        self.signed = bool(sig.is_signed)
        self.is_float = bool(sig.is_float)
        self.scale = sig.scale
        self.offset = sig.offset
        self.scale_f = _f32(sig.scale)       # the f32 build's constants (dbc_frames.h: DBC_R)
        self.offset_f = _f32(sig.offset)
        self.minimum = sig.minimum
        self.maximum = sig.maximum
        self.unit = sig.unit or ""
        self.mask = (1 << sig.length) - 1
        self.kind = _SPECIAL_KIND.get(sig.name, _KIND_FLOAT if self.is_float else _KIND_INT)
        self.field_index = -1
        self.word_frac = None      # the fx32 build's word format of its field (group_layouts: sensor, actuator)
        self.wrap = sig.name in _ANGLES
        # the integer-only conversions (fixed): scale 10**-dec, offset off_q * scale; None if not decimal
        self.dec, self.off_q = decimal_scaling(sig.scale, sig.offset) or (None, None)
        self.min_bits = self.max_bits = None
        if self.is_float:
            if sig.length != 32:
                raise ValueError(f"signal {sig.name}: only float32 is supported")
            self.minimum = _f32(sig.minimum)
            self.maximum = _f32(sig.maximum)
            self.min_bits = _U32.unpack(_F32.pack(self.minimum))[0]
            self.max_bits = _U32.unpack(_F32.pack(self.maximum))[0]
            self.raw_min = self.raw_max = None
            self.invalid_raw = _NAN32_BITS
        else:
            lo = -(1 << (sig.length - 1)) if self.signed else 0
            hi = (1 << (sig.length - 1)) - 1 if self.signed else self.mask
            eps = 1e-6
            rmin = math.ceil((sig.minimum - sig.offset) / sig.scale - eps)
            rmax = math.floor((sig.maximum - sig.offset) / sig.scale + eps)
            self.raw_min = max(lo, rmin)
            self.raw_max = min(hi, rmax)
            # a reserved raw value outside [min|max] marks "invalid"
            self.invalid_raw = lo if self.signed else hi
            if self.raw_min <= self.invalid_raw <= self.raw_max:
                self.invalid_raw = None  # no spare code: non-finite saturates instead


class FrameLayout:
    """One DBC message: header, payload signals, E2E data ID and cycle time.

    Parameters
    ----------
    message : cantools.database.can.Message
        Message from :func:`load_database`.
    """

    def __init__(self, message):
        self.message = message
        self.name = message.name
        self.frame_id = message.frame_id
        self.length = message.length
        self.is_fd = bool(message.is_fd)
        self.cycle_time_ms = message.cycle_time
        self.data_id = int(message.dbc.attributes["E2EDataID"].value)
        sigs = {s.name: s for s in message.signals}
        for name, (start, length) in zip(_HEADER, ((0, 8), (8, 4), (TICK_BITS, TICK_BITS))):
            s = sigs.get(name)
            if s is None or s.start != start or s.length != length or s.is_signed:
                raise ValueError(f"{message.name}: E2E header signal {name} missing or misplaced")
        self.signals = tuple(SignalLayout(s) for s in message.signals if s.name not in _HEADER + _EXTRA)
        extra = {s.name: SignalLayout(s) for s in message.signals if s.name in _EXTRA}
        self.session_sig = extra.get("session")
        self.nonce_sig = extra.get("fw_nonce")
        fv, mac = extra.get("secoc_fv"), extra.get("secoc_mac")
        #: SecOC-authenticated frame: freshness counter bytes L-12..L-9, MAC bytes L-8..L-1
        self.auth = mac is not None
        if (fv is None) != (mac is None) or (self.auth and not (
                mac.start == 8 * (self.length - 8) and mac.length == 64 and fv.start == 8 * (self.length - 12)
                and fv.length == 32)):
            raise ValueError(f"{message.name}: secoc_fv/secoc_mac must be the last 4 + 8 bytes of the frame")
        self.group = None
        self.index_in_group = -1
        self.once_per_tick = False


@functools.lru_cache(maxsize=4)
def frame_layouts(path=DBC_PATH):
    """All frame layouts of the DBC, keyed by frame ID (built once per path).

    Parameters
    ----------
    path : str or pathlib.Path, optional
        DBC file.

    Returns
    -------
    dict[int, FrameLayout]
    """
    db = load_database(path)
    return {m.frame_id: FrameLayout(m) for m in db.messages}


def check_frames(frames: str) -> str:
    """``frames`` if it names a frame set (:data:`FRAME_SETS`), else ValueError."""
    if frames not in _GROUP_MAPS:
        raise ValueError(f"CAN frame set {frames!r}: expected one of {', '.join(FRAME_SETS)}")
    return frames


@functools.lru_cache(maxsize=32)
def group_layouts(group, path=DBC_PATH, frames="classic"):
    """Frames of one vector group with each signal's index into the group vector.

    Parameters
    ----------
    group : str
        One of ``GROUP_FIELDS``.
    path : str or pathlib.Path, optional
        DBC file.
    frames : {"classic", "fd"}, optional
        Frame set (:data:`FRAME_SETS`): the same signals in 8-byte frames or in one CAN FD frame.

    Returns
    -------
    tuple of FrameLayout
        Fresh layout objects (own ``field_index`` values), in first-field order.
    """
    fields = GROUP_FIELDS[group]
    mapping = _GROUP_MAPS[check_frames(frames)][group]
    db = load_database(path)
    frames = []
    by_name = {}
    covered = set()
    for fi, field in enumerate(fields):
        msg_name, sig_name = mapping[field]
        if msg_name not in by_name:
            lay = FrameLayout(db.get_message_by_name(msg_name))
            lay.group = group
            lay.once_per_tick = group in ONCE_PER_TICK
            lay.index_in_group = len(frames)
            by_name[msg_name] = lay
            frames.append(lay)
        lay = by_name[msg_name]
        for s in lay.signals:
            if s.name == sig_name:
                s.field_index = fi
                s.word_frac = _WORD_FRAC[group][fi] if group in _WORD_FRAC else None
                covered.add(field)
    for lay in frames:
        for s in lay.signals:
            if s.field_index < 0:
                raise ValueError(f"{lay.name}.{s.name} is not mapped to a {group} field")
    if covered != set(fields):
        raise ValueError(f"group {group}: fields {set(fields) - covered} not in the DBC")
    return tuple(frames)


def _check_fixed(group, dbc_path, frames):
    """The integer-only conversions need decimal scalings (:func:`decimal_scaling`) of the words' signals."""
    for lay in group_layouts(group, dbc_path, frames):
        for s in lay.signals:
            if s.word_frac is not None and s.dec is None:
                raise ValueError(f"{lay.name}.{s.name}: the fixed conversion needs a scale 10**-d and an integer "
                                 "offset / scale")


def _pack_frame(lay, values, tick, alive, tx, f32=False, fixed=False):
    """Raw frame bytes of one layout; ``tx`` collects saturation / non-finite counts (or None); ``f32``: the
    single-precision conversion, ``fixed``: the integer-only one (:data:`WIRE_REALS`)."""
    raw = ((tick & (TICK_MOD - 1)) << 12) | ((alive & 15) << 8)
    saturated = non_finite = 0
    for s in lay.signals:
        kind = s.kind
        if kind == _KIND_INT and fixed and s.word_frac is not None:
            # the fx32 build: the word (exact: the value is a word's) straight into the raw value
            q = fx_from_double(float(values[s.field_index]), s.word_frac)
            if q == FX_NAN:
                non_finite += 1
            elif not s.raw_min <= fx_div(q * 10 ** s.dec, 1 << s.word_frac) - s.off_q <= s.raw_max:
                saturated += 1
            r = encode_word(q, s.word_frac, s)
        elif kind == _KIND_INT:
            v = float(values[s.field_index])
            if f32:
                v = _f32r(v)      # the f32 build's actuators are float32
            if v - v != 0.0:  # nan or inf
                non_finite += 1
                if s.invalid_raw is not None:
                    r = s.invalid_raw
                else:
                    r = s.raw_min if v < 0 else s.raw_max
            else:
                if s.wrap:
                    v = math.remainder(v, _TAU)
                if f32:
                    r = _raw_f32(v, s)
                    if not (s.raw_min - 0.5 <= _f32r(_f32r(v - s.offset_f) / s.scale_f) <= s.raw_max + 0.5):
                        saturated += 1
                else:
                    # saturated before rounding: the same raw value as round-then-saturate, and no error for a
                    # finite value whose raw value overflows to inf (fw_node.c encode_int does the same)
                    t = (v - s.offset) / s.scale
                    if t <= s.raw_min - 0.5 or t >= s.raw_max + 0.5:
                        r = s.raw_min if t < 0 else s.raw_max
                        saturated += 1
                    else:
                        r = min(max(round(t), s.raw_min), s.raw_max)
        elif kind == _KIND_FLOAT:
            v = float(values[s.field_index])
            if v - v != 0.0:
                non_finite += 1
                r = _NAN32_BITS
            else:
                if v < s.minimum or v > s.maximum:
                    v = s.minimum if v < s.minimum else s.maximum
                    saturated += 1
                r = _U32.unpack(_F32.pack(v))[0]
        else:  # _KIND_TICK_FULL, _KIND_TICK_HI: tick >> 12 (tick12 is in the header)
            r = (tick >> TICK_BITS) & s.mask
        raw |= (r & s.mask) << s.start
    if tx is not None:
        tx.saturated += saturated
        tx.non_finite += non_finite
    if lay.session_sig is not None:
        raw |= (tx.session if tx is not None else 0) << lay.session_sig.start
    if lay.auth:
        ctx = tx.auth
        if lay.nonce_sig is not None:
            raw |= (ctx.nonce or 0) << lay.nonce_sig.start
        raw |= ctx.next_fv(lay.frame_id) << (8 * (lay.length - 12))
        data = bytearray(raw.to_bytes(lay.length, "little"))
        n = lay.length - 8
        # S and N as this node knows them (0 while unbound: the firmware's hello before a session)
        data[n:] = ctx.mac(lay.data_id, ctx.session or 0, ctx.nonce or 0, data[1:n])
    else:
        data = bytearray(raw.to_bytes(lay.length, "little"))
    data[0] = e2e_crc(lay.data_id, data)
    return data


class Transmitter:
    """Encode one vector group into its frames, with alive counters per frame ID.

    Parameters
    ----------
    group : str
        ``"sensor"``, ``"actuator"``, ``"status"``, ``"theta"`` or ``"sync"``.
    dbc_path : str or pathlib.Path, optional
        DBC file.
    frames : {"classic", "fd", "secoc"}, optional
        Frame set (``secoc``: the authenticated frames, ``auth`` required).
    session : int, optional
        Session id carried in HIL_SYNC (masked to the signal's width); default ``auth.session``, else a fresh
        random one (``os.urandom``).
    auth : hil_bridge.can.secoc.SecocContext, optional
        Key, S, N and freshness counters for the ``secoc`` frames.
    real : {"double", "single", "fixed"}, optional
        Conversion of the physical values (:data:`WIRE_REALS`; a firmware's: :func:`wire_real` of its target).

    Notes
    -----
    :meth:`encode` refills and returns the same preallocated ``can.Message`` objects every call
    (python-can's interfaces copy or serialise on ``send``); copy them if you keep them.
    """

    def __init__(self, group, dbc_path=DBC_PATH, frames="classic", session=None, auth=None, real="double"):
        if real not in WIRE_REALS:
            raise ValueError(f"real must be one of {', '.join(WIRE_REALS)}, not {real!r}")
        self._f32 = real == "single"
        self._fixed = real == "fixed"
        if self._fixed:
            _check_fixed(group, dbc_path, frames)
        self.group = group
        self.frames = check_frames(frames)
        self.fields = GROUP_FIELDS[group]
        self.layouts = group_layouts(group, dbc_path, frames)
        self.auth = auth
        if auth is None and any(lay.auth for lay in self.layouts):
            raise ValueError(f"frame set {frames!r} is authenticated: a SecOC context (key) is needed")
        self.session = 0
        for lay in self.layouts:
            if lay.session_sig is not None:
                from .secoc import random_id
                if session is None:
                    session = auth.session if auth is not None and auth.session else random_id(
                        lay.session_sig.length)
                self.session = int(session) & lay.session_sig.mask
        self.alive = [0] * len(self.layouts)
        self.saturated = 0
        self.non_finite = 0
        self.frames_sent = 0
        self.messages = [
            can.Message(arbitration_id=lay.frame_id, is_extended_id=False, is_fd=lay.is_fd,
                        bitrate_switch=False, is_rx=False, dlc=lay.length,
                        data=bytearray(lay.length), check=False)
            for lay in self.layouts]

    def __len__(self):
        return len(self.layouts)

    def encode(self, values, tick):
        """Fill the group's frames for ``tick``.

        Parameters
        ----------
        values : sequence of float
            Group vector in the order of ``GROUP_FIELDS[group]`` (tick fields are ignored: the
            ``tick`` argument is used).
        tick : int
            Full tick number (>= 0); the frames carry ``tick mod 4096``.

        Returns
        -------
        list of can.Message
            The preallocated messages, one per frame, alive counters advanced.
        """
        msgs = self.messages
        for i, lay in enumerate(self.layouts):
            msg = msgs[i]
            msg.data[:] = _pack_frame(lay, values, tick, self.alive[i], self, self._f32, self._fixed)
            msg.timestamp = 0.0
            self.alive[i] = (self.alive[i] + 1) & 15
        self.frames_sent += len(msgs)
        return msgs

    def send(self, bus, values, tick, timeout=0.1):
        """Encode and send all frames of the group on ``bus``.

        Parameters
        ----------
        bus : can.BusABC
            Open bus.
        values : sequence of float
            Group vector.
        tick : int
            Full tick number.
        timeout : float, optional
            Per-frame send timeout in seconds.

        Returns
        -------
        list of can.Message
            The messages sent (preallocated; see class notes).
        """
        msgs = self.encode(values, tick)
        for m in msgs:
            bus.send(m, timeout=timeout)
        return msgs

    def reset(self):
        """Restart alive counters at 0 and clear the counters."""
        self.alive = [0] * len(self.layouts)
        self.saturated = self.non_finite = self.frames_sent = 0


def quantize(group, values, out=None, dbc_path=DBC_PATH, frames="classic", tx_real="double", rx_real="double"):
    """Values as a receiver would decode them after one trip over CAN (for in-process links).

    Parameters
    ----------
    group : str
        Vector group.
    values : sequence of float
        Group vector (tick fields are copied unchanged).
    out : numpy.ndarray, optional
        Destination (float64, group length); allocated if None.
    dbc_path : str or pathlib.Path, optional
        DBC file.
    frames : {"classic", "fd"}, optional
        Frame set (both scale every signal alike, so the result is the same).
    tx_real, rx_real : {"double", "single", "fixed"}, optional
        Conversions of the sender and the receiver (:data:`WIRE_REALS`).

    Returns
    -------
    numpy.ndarray
        Saturated and quantised copy; non-finite inputs stay NaN (on CAN that frame would be
        rejected).
    """
    fields = GROUP_FIELDS[group]
    if out is None:
        out = np.empty(len(fields))
    for lay in group_layouts(group, dbc_path, frames):
        for s in lay.signals:
            i = s.field_index
            v = float(values[i])
            if s.kind in (_KIND_TICK_FULL, _KIND_TICK_HI):
                out[i] = v
            elif v - v != 0.0:
                out[i] = math.nan
            elif s.kind == _KIND_FLOAT:
                out[i] = _f32(min(max(v, s.minimum), s.maximum))
            else:
                if s.wrap:
                    v = math.remainder(v, _TAU)
                if tx_real == "single":
                    v = _f32r(v)
                if v - v != 0.0:
                    out[i] = math.nan
                    continue
                if tx_real == "fixed" and s.word_frac is not None:
                    r = encode_word(fx_from_double(v, s.word_frac), s.word_frac, s)
                else:
                    t = (v - s.offset) / s.scale
                    r = _raw_f32(v, s) if tx_real == "single" else (
                        s.raw_min if t <= s.raw_min else s.raw_max if t >= s.raw_max else round(t))
                if rx_real == "fixed" and s.word_frac is not None:
                    out[i] = fx_to_double(decode_word(r, s, s.word_frac), s.word_frac)
                else:
                    out[i] = _decode_f32(r, s) if rx_real == "single" else r * s.scale + s.offset
    return out


class Receiver:
    """Verify and decode frames of some vector groups into preallocated arrays.

    Parameters
    ----------
    groups : sequence of str
        Groups this receiver accepts (frames of other IDs count as ``unknown_id``).
    out : dict[str, numpy.ndarray], optional
        Caller-owned float64 destination arrays per group (allocated, NaN-filled, otherwise).
    max_counter_step : int, optional
        Largest accepted alive-counter step (1: every lost frame rejects the next one).
    dbc_path : str or pathlib.Path, optional
        DBC file.
    frames : {"classic", "fd", "secoc"}, optional
        Frame set; frames of the other sets are ``unknown_id``.
    auth : hil_bridge.can.secoc.SecocContext, optional
        Key, S, N and freshness state for the ``secoc`` frames (required there).
    real : {"double", "single", "fixed"}, optional
        Conversion of the physical values (:data:`WIRE_REALS`; a firmware's: :func:`wire_real` of its target).

    Attributes
    ----------
    values : dict[str, numpy.ndarray]
        Latest accepted values per group (field order of ``GROUP_FIELDS``).
    frame_ticks : dict[str, numpy.ndarray]
        int64 full tick of the latest accepted frame of each of the group's frames (-1: none yet).
    counts : numpy.ndarray
        int64 counts indexed by :class:`Reason` (``counts[0]`` = accepted).
    expected : dict[str, int or None]
        Per group, frames older than this tick are ``stale_tick``; set with :meth:`expect`.
    resets : int
        Number of accepted HIL_SYNC reset frames.
    session : int or None
        Session id bound by the first accepted HIL_SYNC reset (start); HIL_SYNC of any other session is
        then ``session``.
    conflicts : dict[str, int]
        ``conflict`` rejections per group (a second sender on one of its IDs).
    last_conflict : tuple or None
        (frame ID, full tick) of the latest conflict; per group in ``last_conflicts``.
    """

    def __init__(self, groups, out=None, max_counter_step=1, dbc_path=DBC_PATH, frames="classic", auth=None,
                 real="double"):
        if real not in WIRE_REALS:
            raise ValueError(f"real must be one of {', '.join(WIRE_REALS)}, not {real!r}")
        self._f32 = real == "single"
        self._fixed = real == "fixed"
        self.groups = tuple(groups)
        self.frames = check_frames(frames)
        self.auth = auth
        self.max_counter_step = int(max_counter_step)
        self.values = {}
        self.frame_ticks = {}
        self._by_id = {}
        out = out or {}
        for g in self.groups:
            n = len(GROUP_FIELDS[g])
            arr = out.get(g)
            if arr is None:
                arr = np.full(n, np.nan)
            elif arr.shape != (n,) or arr.dtype != np.float64:
                raise ValueError(f"out[{g!r}] must be float64 of shape ({n},)")
            self.values[g] = arr
            if self._fixed:
                _check_fixed(g, dbc_path, frames)
            lays = group_layouts(g, dbc_path, frames)
            self.frame_ticks[g] = np.full(len(lays), -1, dtype=np.int64)
            for lay in lays:
                if lay.auth and auth is None:
                    raise ValueError(f"frame set {frames!r} is authenticated: a SecOC context (key) is needed")
                # per-ID slot: layout, destination, tick array, scratch, [last alive, last tick,
                # last content (frame bits 12.., alive and CRC excluded)]
                self._by_id[lay.frame_id] = [lay, arr, self.frame_ticks[g],
                                             [0.0] * len(lay.signals), None, None, None]
        self.counts = np.zeros(len(Reason), dtype=np.int64)
        self.expected = dict.fromkeys(self.groups)
        self.resets = 0
        self.last_reason = Reason.ACCEPTED
        self.session = None
        self.conflicts = dict.fromkeys(self.groups, 0)
        self.last_conflict = None
        self.last_conflicts = dict.fromkeys(self.groups)

    # -- counters -------------------------------------------------------------------------------
    @property
    def accepted(self):
        """Number of accepted frames."""
        return int(self.counts[Reason.ACCEPTED])

    @property
    def rejected(self):
        """Number of rejected frames (all reasons)."""
        return int(self.counts[1:].sum())

    def count(self, reason):
        """Count of one reason.

        Parameters
        ----------
        reason : Reason or str
            Reason or its lower-case name (``"bad_crc"``).

        Returns
        -------
        int
        """
        if isinstance(reason, str):
            reason = REASONS.index(reason)
        return int(self.counts[reason])

    def counts_dict(self):
        """All counts as ``{reason name: count}`` (``accepted`` included)."""
        return {name: int(n) for name, n in zip(REASONS, self.counts)}

    # -- state ----------------------------------------------------------------------------------
    @property
    def expected_tick(self):
        """Oldest expected tick over the groups (None if no group has one)."""
        ticks = [t for t in self.expected.values() if t is not None]
        return min(ticks) if ticks else None

    def expect(self, tick, groups=None):
        """Set the oldest acceptable tick.

        Parameters
        ----------
        tick : int or None
            Frames of an older tick are rejected as ``stale_tick``; None disables the check.
        groups : sequence of str, optional
            Groups it applies to (default: all of this receiver's). A plant that has the actuator
            frames of tick k can move the actuator group on to k + 1 while status/theta frames of
            tick k are still draining.
        """
        tick = None if tick is None else int(tick)
        for g in (self.groups if groups is None else groups):
            self.expected[g] = tick

    def reset(self, expected_tick=None):
        """Forget the alive/tick history of every ID (counts are kept).

        Parameters
        ----------
        expected_tick : int or None, optional
            New expected tick of every group.
        """
        for slot in self._by_id.values():
            slot[4] = slot[5] = slot[6] = None
        for ft in self.frame_ticks.values():
            ft[:] = -1
        self.expect(expected_tick)

    def complete(self, group, tick):
        """True if every frame of ``group`` has been accepted for exactly ``tick``.

        Parameters
        ----------
        group : str
            Vector group.
        tick : int
            Full tick.

        Returns
        -------
        bool
        """
        ft = self.frame_ticks[group]
        for i in range(len(ft)):
            if ft[i] != tick:
                return False
        return True

    def group_tick(self, group):
        """Oldest accepted frame tick of the group (-1 if some frame never arrived).

        Parameters
        ----------
        group : str
            Vector group.

        Returns
        -------
        int
        """
        return int(self.frame_ticks[group].min())

    # -- receive --------------------------------------------------------------------------------
    def feed(self, msg):
        """Verify one python-can message; decode it into :attr:`values` if accepted.

        Parameters
        ----------
        msg : can.Message
            Received frame (anything; never raises).

        Returns
        -------
        Reason
            ``Reason.ACCEPTED`` or the rejection reason (also counted).
        """
        try:
            if msg.is_remote_frame or msg.is_error_frame:
                return self._reject(Reason.BAD_FRAME)
            return self.feed_raw(msg.arbitration_id, msg.data, msg.is_extended_id)
        except Exception:  # never raise on wire data
            return self._reject(Reason.BAD_FRAME)

    def _reject(self, reason):
        self.counts[reason] += 1
        self.last_reason = reason
        return reason

    def feed_raw(self, arbitration_id, data, is_extended_id=False):
        """Verify and decode a data frame given as ID and payload bytes.

        Parameters
        ----------
        arbitration_id : int
            CAN ID.
        data : bytes-like
            Payload (its length is the frame length).
        is_extended_id : bool, optional
            True for a 29-bit ID (never used by the bench: ``unknown_id``).

        Returns
        -------
        Reason
            ``Reason.ACCEPTED`` or the rejection reason (also counted).
        """
        try:
            slot = None if is_extended_id else self._by_id.get(arbitration_id)
            if slot is None:
                return self._reject(Reason.UNKNOWN_ID)
            lay = slot[0]
            if len(data) != lay.length:
                return self._reject(Reason.BAD_LENGTH)
            if data[0] != e2e_crc(lay.data_id, data):
                return self._reject(Reason.BAD_CRC)
            if lay.auth and not self._verify(lay, data):
                return self._reject(Reason.AUTH)
            raw = int.from_bytes(data, "little")
            alive = (raw >> 8) & 15
            tick12 = (raw >> 12) & (TICK_MOD - 1)
            scratch = slot[3]
            ok = True
            full_tick = None
            reset = False
            for j, s in enumerate(lay.signals):
                r = (raw >> s.start) & s.mask
                kind = s.kind
                if kind == _KIND_FLOAT:
                    v = _F32.unpack(_U32.pack(r))[0]
                    if not (s.minimum <= v <= s.maximum):  # also false for NaN
                        ok = False
                    scratch[j] = v
                    continue
                if s.signed and r >> (s.length - 1):
                    r -= 1 << s.length
                if kind == _KIND_INT:
                    if r < s.raw_min or r > s.raw_max:
                        ok = False
                    if self._fixed and s.word_frac is not None:      # the fx32 build: raw straight into the word
                        scratch[j] = fx_to_double(decode_word(r, s, s.word_frac), s.word_frac)
                    else:
                        scratch[j] = _decode_f32(r, s) if self._f32 else r * s.scale + s.offset
                    if s.name == "sync_reset" and r == 1:
                        reset = True
                elif kind == _KIND_TICK_FULL:  # HIL_SYNC: the frame names its full tick
                    full_tick = (r << TICK_BITS) | tick12
                    scratch[j] = float(full_tick)
                else:  # tick hi
                    scratch[j] = float((r << TICK_BITS) | tick12)
            last_alive, last_tick = slot[4], slot[5]
            exp = self.expected[lay.group]
            if full_tick is None:
                ref = exp
                if ref is None:
                    ref = last_tick if last_tick is not None else tick12
                full_tick = ref + tick_delta(tick12, ref)
            sig = lay.session_sig
            if sig is not None and self.session is not None and (raw >> sig.start) & sig.mask != self.session:
                return self._reject(Reason.SESSION)      # HIL_SYNC of another plant session
            sig = lay.nonce_sig
            if sig is not None and self.auth.nonce is not None and (raw >> sig.start) & sig.mask != self.auth.nonce:
                return self._reject(Reason.SESSION)      # status of another firmware boot
            content = raw >> 12
            # (the first start is accepted whatever came before it: it restarts the E2E state)
            if last_tick is not None and content != slot[6] and not (reset and self.session is None) and (
                    (alive == last_alive and -ALIVE_MOD < full_tick - last_tick < ALIVE_MOD)
                    or (full_tick == last_tick and lay.once_per_tick)):
                # one sender never sends two different frames with one alive counter, nor two different
                # frames of one tick on a once-per-tick ID: a second sender on this ID
                self.conflicts[lay.group] += 1
                self.last_conflict = self.last_conflicts[lay.group] = (lay.frame_id, full_tick)
                return self._reject(Reason.CONFLICT)
            if not ok:
                # authentic (CRC good) but unusable: keep the sequence moving
                slot[4], slot[5], slot[6] = alive, full_tick, content
                return self._reject(Reason.OUT_OF_RANGE)
            if reset:
                self.reset(expected_tick=full_tick)
                self.resets += 1
            else:
                if (exp is not None and full_tick < exp) or (
                        last_tick is not None and full_tick < last_tick):
                    return self._reject(Reason.STALE_TICK)
                if last_alive is not None:
                    step = (alive - last_alive) & 15
                    if step == 0:
                        return self._reject(Reason.REPEATED_COUNTER)
                    if step > self.max_counter_step:
                        slot[4], slot[5], slot[6] = alive, full_tick, content
                        return self._reject(Reason.SKIPPED_COUNTER)
            slot[4], slot[5], slot[6] = alive, full_tick, content
            if reset and self.session is None and lay.session_sig is not None:
                self.session = (raw >> lay.session_sig.start) & lay.session_sig.mask   # bound: the first start
                if self.auth is not None:
                    self.auth.session = self.session
            elif lay.nonce_sig is not None and self.auth.nonce is None:
                self.auth.nonce = (raw >> lay.nonce_sig.start) & lay.nonce_sig.mask  # the firmware's boot
            dest = slot[1]
            for j, s in enumerate(lay.signals):
                dest[s.field_index] = scratch[j]
            slot[2][lay.index_in_group] = full_tick
            self.counts[0] += 1
            self.last_reason = Reason.ACCEPTED
            return Reason.ACCEPTED
        except Exception:  # never raise on wire data
            return self._reject(Reason.BAD_FRAME)

    def _verify(self, lay, data):
        """SecOC check of an authenticated frame (:mod:`hil_bridge.can.secoc`): MAC, then freshness."""
        ctx = self.auth
        n = len(data) - 8
        covered = data[1:n]
        mac = bytes(data[n:])
        if lay.session_sig is not None:      # HIL_SYNC_A: its own S (the start binds it), this firmware's N
            sig = lay.session_sig
            s_id, n_id = (int.from_bytes(data, "little") >> sig.start) & sig.mask, ctx.nonce or 0
        elif lay.nonce_sig is not None:      # FW_STATE_A: its own N, this plant's S
            sig = lay.nonce_sig
            s_id, n_id = ctx.session or 0, (int.from_bytes(data, "little") >> sig.start) & sig.mask
        else:
            s_id, n_id = ctx.session or 0, ctx.nonce or 0
        ok = hmac.compare_digest(ctx.mac(lay.data_id, s_id, n_id, covered), mac)
        if not ok and lay.nonce_sig is not None and s_id:
            # the firmware's hello frames before it bound a session are MAC'd with S = 0
            ok = hmac.compare_digest(ctx.mac(lay.data_id, 0, n_id, covered), mac)
        if not ok:
            return False
        fv = int.from_bytes(data[n - 4:n], "little")
        if fv <= ctx.rx_fv.get(lay.frame_id, 0):
            return False                     # not fresh: a replay (or a saturated counter)
        ctx.rx_fv[lay.frame_id] = fv
        return True

    def drain(self, bus, timeout=0.0, max_frames=10000):
        """Feed every frame waiting on ``bus`` (first wait up to ``timeout`` s, then no wait).

        Parameters
        ----------
        bus : can.BusABC
            Open bus.
        timeout : float, optional
            Wait for the first frame, seconds.
        max_frames : int, optional
            Bound on frames read in one call.

        Returns
        -------
        int
            Frames read.
        """
        n = 0
        msg = bus.recv(timeout)
        while msg is not None:
            self.feed(msg)
            n += 1
            if n >= max_frames:
                break
            msg = bus.recv(0.0)
        return n


def firmware_receiver(out=None, **kwargs):
    """Receiver for frames plant -> firmware (sync, sensor). See :class:`Receiver`."""
    return Receiver(FIRMWARE_RX_GROUPS, out=out, **kwargs)


def plant_receiver(out=None, **kwargs):
    """Receiver for frames firmware -> plant (actuator, status, theta). See :class:`Receiver`."""
    return Receiver(PLANT_RX_GROUPS, out=out, **kwargs)


def monitor_receiver(out=None, **kwargs):
    """Receiver for every bench frame (a bus monitor). See :class:`Receiver`."""
    return Receiver(tuple(GROUP_FIELDS), out=out, **kwargs)
