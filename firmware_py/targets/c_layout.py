"""The memory layout shared by the C step code (``firmware_py/c/``) and its ctypes mirrors, written once.

Every index, enum and struct that both sides must agree on is a Python table here or in the module that owns
it (sensor/actuator/telemetry order, Mode and Fault of :mod:`firmware_py.vehicle.firmware`, the channel fault
bits of :mod:`firmware_py.dac.channel`, the overflow signals of :mod:`.float_channel`). From them this module
builds

- the ctypes mirrors :class:`F32ChannelState` (``cf32_state``), :class:`FxChannelState` (``cfx_state``) and
  :class:`VehicleCState` (``veh_state``), and
- the C header :file:`firmware_py/c/layout.h` (:func:`header_text`): the same structs, the index enums and
  counts, the Mode/Fault enums and names, the c-fx32 buffer offsets, kernels and signals.

The header is committed (the C sources include it) and regenerated with
``python -m firmware_py.targets.c_layout``; ``tests/test_c_layout.py`` fails when it is stale, and the loader
(:mod:`.c_build`) refuses to run a library built from a stale one. A pointer member ``name`` of a C struct is
the ctypes field ``p_name`` (an address), so that the Python attribute ``name`` can be the numpy view.
"""
from __future__ import annotations

import ctypes
import pathlib
import sys

from ..dac.channel import FAULT_INPUT, FAULT_OUTPUT
from ..vehicle.firmware import ACTUATOR_FIELDS, SENSOR_FIELDS, TELEMETRY_FIELDS, Fault, Mode
from ..vehicle.mission import KIND_WAYPOINTS
from .fixed import _GUARD
from .float_channel import SIGNALS

__all__ = ["ABI_VERSION", "HEADER", "REGENERATE", "FX_OFF", "FX_KERNELS", "VEH_SEG_COLS", "CF32_STATE", "CFX_STATE",
           "VEH_STATE", "F32ChannelState", "FxChannelState", "VehicleCState", "struct_fields", "header_text",
           "write_header"]

#: version stamped into every state struct (``abi``)
ABI_VERSION = 1
#: the generated header
HEADER = pathlib.Path(__file__).resolve().parents[1] / "c" / "layout.h"
#: the command that rewrites it
REGENERATE = "python -m firmware_py.targets.c_layout"
#: columns of a mission segment row (t0, x, y, z, psi, u, r, zdot: :mod:`firmware_py.guidance.reference`)
VEH_SEG_COLS = 8

#: c-fx32 buffer regions in order: constants, then the state [STATE0, STATE1) that reset zeroes
FX_OFF = ("AY", "AU", "AQY", "AQU", "AM", "QC", "CONSTS", "THETA0", "FM", "FE", "FL", "FD", "FT", "FC", "FTH", "FB",
          "FZ", "FYD", "STATE0", "ZY", "ZU", "ZQY", "ZQU", "ZM", "PHI", "XR", "GPHI", "GX", "TMAT", "CVEC", "TC_AUG",
          "ZC", "THETA", "THETA_PREV", "UR", "YMR", "YPREV", "VPREV", "MI", "EI", "LI", "DI", "XI", "ACC", "STATE1")
#: c-fx32 integer kernels (parameter blocks of the MatVec / Terms kernels of :mod:`.fixed`), in order
FX_KERNELS = ("Y", "U", "QY", "QU", "M", "X", "CTL", "GPHI", "GX", "T", "C", "PV", "YM")

# struct members: (C type, names, comment); "T *" is a pointer (ctypes field p_<name>), "T[N]" an array whose
# N is an int or a count macro of the header
CF32_STATE = (
    ("double", ("u", "u_raw", "x", "y_model", "track_err", "y_prev", "v_prev"),
     "outputs and per-tick scalars (doubles: the Python code keeps them as Python floats)"),
    ("double", ("u_min", "u_max", "gp_min_abs", "gp_sign"), "limits and g_p bound"),
    ("int64_t", ("tick", "input_rejects", "output_rejects", "gp_bound_hits", "sat_freezes", "adapt_ticks"),
     "counters"),
    ("int32_t", ("sat", "faults", "first", "abi"), None),
    ("int32_t", ("n", "nf", "npar", "nm", "tc_hold", "sat_freeze", "gp_bound_on", "substeps"),
     "dimensions and switches"),
    ("float", ("pstar0", "tc_decay", "tc_gain", "decay_hi", "decay_lo", "h", "lam", "pad0"),
     "float32 scalar constants"),
    ("float *", ("f_phi", "f_gy_prev", "f_gy_now", "f_gu"),
     "constants: regressor filter 1/(p* q): nf x nf, nf, nf, nf"),
    ("float *", ("q_phi", "q_gy_prev", "q_gy_now", "q_gu"), "control-law filter 1/q: n x n, n, n, n"),
    ("float *", ("m_phi", "m_g"), "reference model: nm x nm, nm"),
    ("float *", ("q_coef", "theta0"), "n + 1, npar"),
    ("float *", ("w_y", "w_u", "xq_y", "xq_u", "m", "phi"), "signals"),
    ("float *", ("tc_hi", "tc_lo", "tc_inc"), "packed [T row-major, C], npar^2 + npar each"),
    ("float *", ("t_used", "c_used"), "held T (npar x npar) and C (npar)"),
    ("float *", ("theta", "uh"), "neuron outputs V = theta and inputs U"),
    ("float *", ("chol", "tmp", "ystage", "theta_prev", "u_est_prev", "tmp_f"), None),
)
CFX_STATE = (
    ("double", ("u", "u_raw", "x", "y_model", "track_err", "u_min", "u_max", "u_scale", "x_scale", "ym_scale",
                "q_big"), None),
    ("double[3]", ("q_xbig", "q_hi_f", "q_lo_f"), "quantizers of y, v, u"),
    ("int64_t", ("tick", "input_rejects", "output_rejects", "gp_bound_hits", "sat_freezes", "adapt_ticks"), None),
    ("int64_t", ("ovf_total",), "sum of ovf[0..CFX_NSIG), refreshed at the end of every step (telemetry)"),
    ("int64_t", ("hi_w", "lo_w", "u_lo", "u_hi", "gp_min", "gp_sign", "hl_raw", "hl_frac"), None),
    ("int64_t[3]", ("q_hi", "q_frac", "q_hi_exact"), None),
    ("int32_t", ("sat", "faults", "first", "abi", "n", "nf", "npar", "nm", "tc_hold", "sat_freeze", "gp_bound_on",
                 "substeps"), None),
    ("int64_t[CFX_NOFF]", ("off",), "offset of each CFX_* region in B"),
    ("int64_t[CFX_NK]", ("koff", "kanyl"), "offset of each kernel's parameters in B, its pre-shift flag"),
    ("int64_t *", ("B",), "the int64 buffer"),
    ("int64_t *", ("ovf",), "OverflowCounters.counts (CFX_NSIG)"),
    ("double *", ("theta",), "float view of theta for telemetry (npar)"),
    ("const double *", ("theta_scale",), None),
)
VEH_STATE = (
    ("double", ("ts", "kx", "ky", "kpsi", "kz", "r0", "u_cmd_min", "u_cmd_max", "r_cmd_max", "zdot_cmd_max",
                "surf_max", "rpm_min", "rpm_max", "spd_unit", "adp_min_speed"),
     "pulled parameters (written by Python's _pull_params)"),
    ("double", ("sns_speed", "sns_rate", "sns_pos", "sns_zmin", "sns_zmax", "sns_tilt", "sns_zdot"), None),
    ("double", ("sns_acc", "sns_angacc", "sns_vel_tol", "sns_rate_tol", "sns_pos_tol", "sns_att_tol"),
     "per-tick bounds"),
    ("double", ("mission_t", "z_prev", "y_crs", "y_dep", "y_spd"), "scalar state"),
    ("int64_t", ("zdot_mode", "wd_stale", "wd_recov", "wd_resume", "param_version", "rebuild_pending"),
     "integer parameters and state (booleans 0/1)"),
    ("int64_t", ("mode", "armed", "faults_active", "faults_latched", "tick", "mission_ticks", "mission_clock",
                 "mission_index"), None),
    ("int64_t", ("failsafe_from_mission", "bad_ticks", "good_ticks", "input_rejects", "stale_ticks",
                 "watchdog_trips"), None),
    ("int64_t", ("overflow_count", "adapting", "have_z", "z_age", "n_seg", "mission_kind", "abi"),
     "have_z, z_age: a last accepted frame (sens) exists, ticks since it (the plausibility reference)"),
    ("void *", ("seg", "sens", "ref", "err", "cmd", "out"),
     "arrays in the image's dtype: seg (n x VEH_SEG_COLS), sens, ref (7), err (4), cmd (3), out"),
    ("double *", ("telemetry", "sns_lim", "sens_in", "act"),
     "float64 arrays: telemetry, sns_lim, sensor input, actuator output"),
    ("void *", ("crs", "dep", "spd"), "channel states (cf32_state* or cfx_state*)"),
)

_CTYPES = {"double": ctypes.c_double, "int64_t": ctypes.c_int64, "int32_t": ctypes.c_int32, "float": ctypes.c_float}
_COUNTS = {"CFX_NOFF": len(FX_OFF), "CFX_NK": len(FX_KERNELS)}


def struct_fields(table) -> list:
    """ctypes ``_fields_`` of a struct table (pointers as ``p_<name>`` addresses, arrays as ctypes arrays)."""
    out = []
    for ctype, names, _ in table:
        if ctype.endswith("*"):
            out += [("p_" + k, ctypes.c_void_p) for k in names]
        elif "[" in ctype:
            base, count = ctype[:-1].split("[")
            n = _COUNTS[count] if count in _COUNTS else int(count)
            out += [(k, _CTYPES[base] * n) for k in names]
        else:
            out += [(k, _CTYPES[ctype]) for k in names]
    return out


class F32ChannelState(ctypes.Structure):
    """``cf32_state`` of :file:`layout.h`; array fields are ``p_<name>`` addresses.

    Python attributes set by :func:`firmware_py.targets.c_channel.init_f32`: ``theta`` (float32 view),
    ``overflow``, ``image``, ``target``, ``buf`` (the float buffer the arrays live in) and ``arrays``
    ({name: float32 view}).
    """

    _fields_ = struct_fields(CF32_STATE)


class FxChannelState(ctypes.Structure):
    """``cfx_state`` of :file:`layout.h`.

    Python attributes set by :func:`firmware_py.targets.c_channel.init_fx32`: ``theta`` (float64 view),
    ``overflow`` (counts written by C), ``image``, ``target``, ``buf`` (the int64 buffer), ``raw`` ({name:
    int64 view}: 'zy', 'zu', 'zqy', 'zqu', 'zm', 'phi', 't_mat', 'c_vec', 'tc_aug', 'theta_raw', ...).
    """

    _fields_ = struct_fields(CFX_STATE)


class VehicleCState(ctypes.Structure):
    """``veh_state`` of :file:`layout.h`."""

    _fields_ = struct_fields(VEH_STATE)


# ------------------------------------------------------------------------------------------- the header
def _c_name(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name).upper()


def _wrap(items, indent: str, width: int = 116) -> list[str]:
    lines, cur = [], indent
    for i, item in enumerate(items):
        piece = item + ("," if i < len(items) - 1 else "")
        if len(cur) + len(piece) + 1 > width and cur.strip():
            lines.append(cur.rstrip())
            cur = indent
        cur += piece + " "
    lines.append(cur.rstrip())
    return lines


def _enum(comment: str, names, count: str | None = None, values=None) -> list[str]:
    items = [f"{n} = {i if values is None else values[i]}" for i, n in enumerate(names)]
    if count is not None:
        items.append(f"{count} = {len(names)}")
    return [f"/* {comment} */", "enum {"] + _wrap(items, "    ") + ["};"]


def _names(macro: str, names, comment: str) -> list[str]:
    body = _wrap([f'"{n}"' for n in names], "    ")
    return [f"/* {comment} */", f"#define {macro} {{ \\"] + [line + " \\" for line in body] + ["}"]


def _signal_names() -> list[str]:
    # "m" (reference-model state) and "M" (implicit solve matrix) differ only in case: the lower one gets a "_"
    upper = [s.upper() for s in SIGNALS]
    return [f"CFX_SIG_{_c_name(s)}" + ("_" if upper.count(s.upper()) > 1 and s != s.upper() else "")
            for s in SIGNALS]


def _struct(name: str, table) -> list[str]:
    out = ["typedef struct {"]
    for ctype, names, comment in table:
        if comment:
            out.append(f"    /* {comment} */")
        if ctype.endswith("*"):
            decl = [f"*{k}" for k in names]
            ctype = ctype[:-1].rstrip()
        elif "[" in ctype:
            ctype, count = ctype[:-1].split("[")
            decl = [f"{k}[{count}]" for k in names]
        else:
            decl = list(names)
        for line in _wrap(decl, "    " + ctype + " "):        # one declaration per line
            out.append(line.rstrip(",") + ";")
    return out + [f"}} {name};"]


def _telemetry_stride() -> int:
    i = {n: k for k, n in enumerate(TELEMETRY_FIELDS)}
    stride = i["dep_h1"] - i["crs_h1"]
    for n in TELEMETRY_FIELDS:
        if n.startswith("crs_"):
            if not (i["dep_" + n[4:]] - i[n] == stride and i["spd_" + n[4:]] - i[n] == 2 * stride):
                raise ValueError("the three channels' telemetry blocks differ in layout: vehicle.c indexes them "
                                 "with one stride")
    return stride


def header_text() -> str:
    """The text of :file:`firmware_py/c/layout.h` for the current Python tables."""
    faults = [(m.name, int(m.value)) for m in Fault if int(m.value)]
    lines = [
        f"/* layout.h: GENERATED by `{REGENERATE}` from the Python tables of",
        " * firmware_py/targets/c_layout.py (and the vehicle, channel and target modules it reads). DO NOT EDIT:",
        " * change the Python tables and regenerate (tests/test_c_layout.py checks this file is current).",
        " * The ctypes mirrors (F32ChannelState, FxChannelState, VehicleCState) are built from the same tables. */",
        "#ifndef HOPFIELD_AUV_LAYOUT_H",
        "#define HOPFIELD_AUV_LAYOUT_H",
        "",
        "#include <stdint.h>",
        "",
        f"#define HA_ABI_VERSION {ABI_VERSION}",
        "",
        "/* DAC channel fault bits (firmware_py.dac.channel) */",
        f"#define DAC_FAULT_INPUT {FAULT_INPUT}",
        f"#define DAC_FAULT_OUTPUT {FAULT_OUTPUT}",
        "",
        *_enum("vehicle modes (firmware_py.vehicle.firmware.Mode)", [f"VEH_{m.name}" for m in Mode],
               values=[int(m.value) for m in Mode]),
        *_names("VEH_MODE_NAMES", [m.name for m in Mode], "their names, by value"),
        *_enum("fault bits (firmware_py.vehicle.firmware.Fault)", [f"VEH_F_{n}" for n, _ in faults],
               values=[v for _, v in faults]),
        *_names("VEH_FAULT_NAMES", [n for n, _ in faults], "their names, in bit order"),
        f"#define VEH_KIND_WAYPOINTS {KIND_WAYPOINTS}   /* firmware_py.vehicle.mission */",
        f"#define VEH_SEG_COLS {VEH_SEG_COLS}   /* mission segment row: t0 x y z psi u r zdot */",
        "",
        *_enum("sensor vector (firmware_py.vehicle.firmware.SENSOR_FIELDS)",
               [f"VEH_S_{_c_name(n)}" for n in SENSOR_FIELDS], "VEH_N_SENS"),
        *_enum("actuator vector (ACTUATOR_FIELDS)", [f"VEH_A_{_c_name(n)}" for n in ACTUATOR_FIELDS], "VEH_N_ACT"),
        *_enum("telemetry vector (TELEMETRY_FIELDS)", [f"VEH_T_{_c_name(n)}" for n in TELEMETRY_FIELDS],
               "VEH_N_TELEM"),
        f"#define VEH_T_CH_STRIDE {_telemetry_stride()}   /* crs_*, dep_*, spd_*: one block per channel */",
        "",
        f"#define CFX_GUARD {_GUARD}   /* accumulator fraction bits below the output LSB (implicit solve) */",
        *_enum("c-fx32 overflow counter index of each signal (firmware_py.targets.float_channel.SIGNALS)",
               _signal_names(), "CFX_NSIG"),
        *_enum("c-fx32 buffer regions: constants, then the state [STATE0, STATE1) that reset zeroes",
               [f"CFX_{n}" for n in FX_OFF], "CFX_NOFF"),
        *_enum("c-fx32 kernels (parameters of the MatVec / Terms kernels)", [f"CFX_K_{n}" for n in FX_KERNELS],
               "CFX_NK"),
        "",
        "/* c-f32 channel state (channel_f32.h); its arrays point into one float buffer (cf32_layout) */",
        *_struct("cf32_state", CF32_STATE),
        "",
        "/* c-fx32 channel state (channel_fx.h); every array lives in B at the offsets off[] and koff[] */",
        *_struct("cfx_state", CFX_STATE),
        "",
        "/* vehicle state (vehicle.h); every scalar member is 8 bytes: no padding */",
        *_struct("veh_state", VEH_STATE),
        "",
        "#endif",
    ]
    return "\n".join(lines) + "\n"


def write_header(path: pathlib.Path = HEADER) -> bool:
    """Write :func:`header_text` to ``path``; True if the file changed."""
    text = header_text()
    if path.exists() and path.read_text() == text:
        return False
    path.write_text(text)
    return True


if __name__ == "__main__":
    changed = write_header()
    print(f"{HEADER}: {'written' if changed else 'up to date'}", file=sys.stderr)
