"""The C frame tables of the firmware node (``firmware_py/c/dbc_frames.h``), generated from ``auv_hil.dbc``.

The C node (:file:`firmware_py/c/fw_node.c`) packs and checks the ``classic`` frames of the DBC without a DBC
parser: this module reads them through :func:`hil_bridge.can.codec.group_layouts` (the same layouts the Python
codec uses) and writes per frame its ID, length, E2E data ID and cycle time, and per signal its start bit,
length, sign, kind, scale and offset (each as a float32 literal and as a double literal: the f32 build uses
the first, the host tests' codec build the second, :data:`DBC_R` picks one; the fx32 build has none of them),
the integer constants of the fx32 build's conversions (the decimal exponent ``dec`` of the scale 10^-dec, the
integer offset / scale ``off_q``, the float32 bits of a float signal's limits; checked at generation), raw limits, invalid raw value and the index
the signal has in the firmware's vectors (``VEH_S_*`` for sensors, ``VEH_A_*`` for actuators, ``VEH_T_*``
for telemetry, a ``DBC_ST_*`` code for the node's own values). The operator commands every mission starts
with (:data:`hil_bridge.scenarios.config.MISSION_COMMANDS`) are written as ``FW_CMD_*`` names with their tick.

Regenerate with ``python -m hil_bridge.can.c_frames``; ``tests/test_fw_node.py`` fails when the committed
header is stale. Both scale literals are exact (the float32 one is written as the double of the float32 value),
so the Python mirror of the conversions (:func:`hil_bridge.can.codec.wire_real`) uses the same numbers.
"""
from __future__ import annotations

import pathlib
import struct

from firmware_py.vehicle.layout import ACTUATOR_FIELDS, SENSOR_FIELDS, TELEMETRY_FIELDS

from .codec import DBC_PATH, _KIND_FLOAT, _KIND_INT, _KIND_TICK_FULL, _KIND_TICK_HI, group_layouts

__all__ = ["HEADER", "REGENERATE", "header_text", "FRAME_SET", "RX_GROUPS", "TX_GROUPS", "f32_literal"]

HEADER = pathlib.Path(__file__).resolve().parents[2] / "firmware_py" / "c" / "dbc_frames.h"
REGENERATE = "python -m hil_bridge.can.c_frames"
#: the frame set of the serial line (8-byte frames, THETA_* CAN FD)
FRAME_SET = "classic"
RX_GROUPS = ("sync", "sensor")
TX_GROUPS = ("actuator", "status", "theta")
_CH = {"course": "crs", "depth": "dep", "surge": "spd"}
# signal kinds of the C table (DBC_K_*)
_KINDS = {_KIND_INT: "DBC_K_INT", _KIND_FLOAT: "DBC_K_F32", _KIND_TICK_FULL: "DBC_K_TICK_FULL",
          _KIND_TICK_HI: "DBC_K_TICK_HI"}
# the node's own values (not vector entries): status fields and the HIL_SYNC flags
_STATUS = {"mode": "VEH_T_MODE", "fault_bits": "VEH_T_FAULTS_ACTIVE", "overflow_count": "VEH_T_OVERFLOW_COUNT",
           "rejected_count": "DBC_ST_REJECTED", "tick": "DBC_ST_TICK"}
_SYNC = {"tick": "DBC_ST_TICK", "reset": "DBC_ST_RESET", "run": "DBC_ST_RUN"}
# (command name, value) of MISSION_COMMANDS -> the FW_CMD_* of fw.h
_COMMANDS = {("arm", None): "FW_CMD_ARM", ("disarm", None): "FW_CMD_DISARM", ("mode", "MISSION"): "FW_CMD_MISSION",
             ("mode", "STANDBY"): "FW_CMD_STANDBY"}


def f32_literal(x: float) -> str:
    """C literal of the float32 nearest to ``x``, written exactly (``repr`` of that value, suffix ``f``)."""
    v = struct.unpack("<f", struct.pack("<f", float(x)))[0]
    s = repr(v)
    return (s if ("e" in s or "." in s) else s + ".0") + "f"


def _f64_literal(x: float) -> str:
    s = repr(float(x))
    return s if ("e" in s or "." in s) else s + ".0"


def _int_literal(v: int) -> str:
    """C literal of an int32 (the most negative one as an expression: ``-2147483648`` is not an int literal)."""
    return f"({v + 1} - 1)" if v == -(1 << 31) else str(v)


def _index(group: str, field: str) -> str:
    if group == "sensor":
        return f"VEH_S_{field.upper()}"
    if group == "actuator":
        return f"VEH_A_{field.upper()}"
    if group == "status":
        return _STATUS[field]
    if group == "sync":
        return _SYNC[field]
    ch, _, p = field.partition("_")
    name = f"{_CH[ch]}_{p}"
    assert name in TELEMETRY_FIELDS, name
    return f"VEH_T_{name.upper()}"


def _check_word_range(lay, s):
    """fw_node.c's integer conversions stay inside int64 for this signal: (raw + o) 2^f and word 10^d below 2^61
    (fx_div's operand bound)."""
    if s.word_frac is None:
        return
    big = max(abs(s.raw_min + s.off_q), abs(s.raw_max + s.off_q)) << s.word_frac
    if big >= 1 << 61 or (2 ** 31) * 10 ** s.dec >= 1 << 61:
        raise ValueError(f"{lay.name}.{s.name}: its integer conversion would overflow int64 (fraction "
                         f"{s.word_frac}, 10^{s.dec})")


def _group_rows(group):
    from .codec import GROUP_FIELDS
    fields = GROUP_FIELDS[group]
    frames, signals = [], []
    for lay in group_layouts(group, DBC_PATH, FRAME_SET):
        first = len(signals)
        sigs = list(lay.signals)
        if lay.session_sig is not None:
            sigs.append(lay.session_sig)
        for s in sigs:
            if s is lay.session_sig:
                idx, kind = "DBC_ST_SESSION", "DBC_K_INT"
            else:
                idx, kind = _index(group, fields[s.field_index]), _KINDS[s.kind]
            if s.is_float:
                lo = hi = inv = 0
                has_inv = 1
                mn, mx = s.minimum, s.maximum
                dec, off_q, bmin, bmax = 0, 0, s.min_bits, s.max_bits
            else:
                lo, hi = s.raw_min, s.raw_max
                has_inv = 0 if s.invalid_raw is None else 1
                inv = 0 if s.invalid_raw is None else s.invalid_raw
                mn, mx = s.minimum, s.maximum
                if s.dec is None:
                    raise ValueError(f"{lay.name}.{s.name}: the fx32 build's integer conversions need a scale "
                                     f"10^-d and an integer offset / scale (scale {s.scale!r}, offset {s.offset!r})")
                dec, off_q, bmin, bmax = s.dec, s.off_q, 0, 0
                _check_word_range(lay, s)
            signals.append(
                f"    {{{s.start:3d}, {s.length:2d}, {int(s.signed)}, {kind}, {idx}, {_int_literal(lo)}, {hi}, "
                f"{has_inv}, "
                f"{_int_literal(inv)}, {dec}, {_int_literal(off_q)}, 0x{bmin:08X}u, 0x{bmax:08X}u "
                f"DBC_REALS(DBC_R({f32_literal(s.scale)}, {_f64_literal(s.scale)}), "
                f"DBC_R({f32_literal(s.offset)}, {_f64_literal(s.offset)}), "
                f"DBC_R({f32_literal(mn)}, {_f64_literal(mn)}), DBC_R({f32_literal(mx)}, {_f64_literal(mx)}))}},"
                f"  /* {lay.name}.{s.name} */")
        frames.append(f"    {{0x{lay.frame_id:03X}, {lay.length:2d}, {int(lay.is_fd)}, {lay.data_id}, "
                      f"{lay.cycle_time_ms or 0}, {first}, {len(signals) - first}}},  /* {lay.name} */")
    return frames, signals


def header_text() -> str:
    """The text of :file:`firmware_py/c/dbc_frames.h` for the current DBC and tables."""
    from hil_bridge.scenarios.config import MISSION_COMMANDS

    out = [f"""/* dbc_frames.h: GENERATED by `{REGENERATE}` from hil_bridge/can/auv_hil.dbc (frame set
 * {FRAME_SET}). DO NOT EDIT: change the DBC and regenerate (tests/test_fw_node.py checks that this file is current).
 * The frame tables of the C firmware node (fw_node.c): ids, lengths, E2E data IDs, cycle times, signals.
 * Every signal is Intel (little-endian) bit order; raw = round((value - offset) / scale), saturated to
 * [raw_min, raw_max]; a non-finite value is sent as invalid_raw (has_invalid) or saturated. The fx32 build
 * converts with integers only: word = fx_div((raw + off_q) 2^f, 10^dec), raw = fx_div(word 10^dec, 2^f) - off_q. */
#ifndef HOPFIELD_AUV_DBC_FRAMES_H
#define HOPFIELD_AUV_DBC_FRAMES_H

#include <stdint.h>
#include "layout.h"   /* VEH_S_*, VEH_A_*, VEH_T_* */

/* the physical type of a scaled value: float in the f32 build, double in the host tests' codec build; the fx32
 * build has none (integer only: its conversions use dec, off_q, min_bits, max_bits) */
#if defined(FW_BUILD_FX32)
#define DBC_REALS(scale, offset, minimum, maximum)
#elif defined(FW_BUILD_F32)
typedef float dbc_real;
#define DBC_R(f32, f64) (f32)
#define DBC_REALS(scale, offset, minimum, maximum) , scale, offset, minimum, maximum
#else
typedef double dbc_real;
#define DBC_R(f32, f64) (f64)
#define DBC_REALS(scale, offset, minimum, maximum) , scale, offset, minimum, maximum
#endif

enum {{ DBC_K_INT = 0, DBC_K_F32 = 1, DBC_K_TICK_FULL = 2, DBC_K_TICK_HI = 3 }};
/* node values a signal can carry (negative: not a vector index) */
enum {{ DBC_ST_TICK = -1, DBC_ST_RESET = -2, DBC_ST_RUN = -3, DBC_ST_SESSION = -4, DBC_ST_REJECTED = -5 }};
enum {{ DBC_E2E_HEADER_BITS = 24, DBC_TICK_BITS = 12, DBC_ALIVE_MOD = 16 }};

typedef struct {{
    uint16_t start;      /* first bit (Intel numbering) */
    uint8_t length;      /* bits, <= 32 */
    uint8_t is_signed;
    int8_t kind;         /* DBC_K_* */
    int8_t index;        /* VEH_S_* / VEH_A_* / VEH_T_* or DBC_ST_* */
    int32_t raw_min, raw_max;
    uint8_t has_invalid;
    int32_t invalid_raw; /* float32 signals: NaN bits are sent instead */
    int8_t dec;          /* scaled integers: scale = 10^-dec exactly (the DBC's decimal) */
    int32_t off_q;       /* scaled integers: offset / scale, an integer */
    uint32_t min_bits, max_bits;   /* float32 signals: the float32 bits of [minimum|maximum] */
#if !defined(FW_BUILD_FX32)
    dbc_real scale, offset, minimum, maximum;
#endif
}} dbc_signal;

typedef struct {{
    uint16_t id;         /* 11-bit CAN ID */
    uint8_t length;      /* bytes */
    uint8_t is_fd;
    uint16_t data_id;    /* E2E data ID (DBC attribute E2EDataID) */
    uint16_t cycle_ms;   /* GenMsgCycleTime */
    uint8_t first_signal, n_signals;
}} dbc_frame;
"""]
    for direction, groups in (("RX", RX_GROUPS), ("TX", TX_GROUPS)):
        frames, signals = [], []
        bounds = []
        for g in groups:
            f0 = len(frames)
            fr, sg = _group_rows(g)
            base = len(signals)
            for line in fr:      # re-base the frames' first_signal onto this direction's signal table
                head, rest = line.split("{", 1)
                parts = rest.split(", ")
                parts[5] = str(int(parts[5]) + base)
                frames.append(head + "{" + ", ".join(parts))
            signals += sg
            bounds.append((g, f0, len(frames) - f0))
        if direction == "RX":
            # fw_node.c keeps a received frame in one 64-bit word and at most DBC_RX_MAX_SIGNALS decoded values
            lays = [lay for g in groups for lay in group_layouts(g, DBC_PATH, FRAME_SET)]
            if max(lay.length for lay in lays) > 8:
                raise ValueError("fw_node.c receives frames of at most 8 bytes")
            n_max = max(len(lay.signals) + (lay.session_sig is not None) for lay in lays)
            out.append(f"#define DBC_RX_MAX_SIGNALS {n_max}")
        which = "received (plant -> firmware)" if direction == "RX" else "sent (firmware -> plant)"
        out.append(f"/* frames the firmware {which}, grouped: " + ", ".join(f"{g} [{a}, {a + n})" for g, a, n in bounds)
                   + " */")
        for g, a, n in bounds:
            out.append(f"#define DBC_{direction}_{g.upper()}_FIRST {a}\n#define DBC_{direction}_{g.upper()}_N {n}")
        out.append(f"#define DBC_N_{direction}_FRAMES {len(frames)}\n#define DBC_N_{direction}_SIGNALS {len(signals)}")
        out.append(f"static const dbc_signal DBC_{direction}_SIGNALS[DBC_N_{direction}_SIGNALS] = {{\n"
                   + "\n".join(signals) + "\n};")
        out.append(f"static const dbc_frame DBC_{direction}_FRAMES[DBC_N_{direction}_FRAMES] = {{\n"
                   + "\n".join(frames) + "\n};\n")
    cmds = []
    for k, name, value in MISSION_COMMANDS:
        cmds.append(f"    {{{k}, {_COMMANDS[(name, value)]}}},  /* {name}{'' if value is None else ' ' + value} */")
    out.append("/* the operator commands every mission starts with (hil_bridge.scenarios.config.MISSION_COMMANDS):\n"
               " * {tick, FW_CMD_*} (the FW_CMD_* values are fw.h's) */\n"
               f"#define FW_N_MISSION_COMMANDS {len(cmds)}\n"
               "#define FW_MISSION_COMMANDS { \\\n" + " \\\n".join(c for c in cmds) + " \\\n}\n")
    out.append("/* layout.h and this file agree on the vectors (else: regenerate both) */\n"
               f"typedef char dbc_layout_check[(VEH_N_SENS == {len(SENSOR_FIELDS)} && VEH_N_ACT == "
               f"{len(ACTUATOR_FIELDS)} && VEH_N_TELEM == {len(TELEMETRY_FIELDS)}) ? 1 : -1];\n\n#endif\n")
    return "\n".join(out)


if __name__ == "__main__":
    if not HEADER.exists() or HEADER.read_text() != header_text():
        HEADER.write_text(header_text())
        print(f"{HEADER}: written")
