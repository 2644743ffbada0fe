"""The memory layout shared by the C step code (``firmware_py/c/``) and its ctypes mirrors, written once.

From the Python tables (here: the three state structs' members and the c-fx32 buffer regions; in their own
modules: sensor/actuator/telemetry order, Mode, Fault, the channel fault bits, the overflow signals) this
module builds the ctypes mirrors and the text of :file:`firmware_py/c/layout.h` (:func:`header_text`), which
the C sources include. Regenerate it with ``python -m firmware_py.targets.c_layout``; tests/test_c_layout.py
fails when the committed file is stale and :mod:`.c_build` refuses to load a library built from it. A C
pointer member ``name`` is the ctypes field ``p_name`` (an address): the attribute ``name`` is its numpy view.
"""
from __future__ import annotations

import ctypes
import pathlib
import re

from ..dac.channel import FAULT_INPUT, FAULT_OUTPUT
from ..vehicle.layout import ACTUATOR_FIELDS, SENSOR_FIELDS, TELEMETRY_FIELDS, Fault, Mode
from ..vehicle.mission import KIND_WAYPOINTS
from fixedpoint.kernels import GUARD_FRAC as _GUARD
from .float_channel import SIGNALS
from .fw_api import FW_BUILDS, FW_COMMANDS, FW_ERRORS, FW_IMAGE_VERSION, FW_MAGIC, FW_REFUSALS
from ..params import PARAMS
from ..vehicle.fx_formats import ACTUATOR_FRAC, SENSOR_FRAC

__all__ = ["ABI_VERSION", "HEADER", "REGENERATE", "FX_OFF", "FX_KERNELS", "VEH_SEG_COLS", "F32ChannelState",
           "FxChannelState", "VehicleCStateFx", "VehicleCStateF32", "header_text", "fx_formats_block", "vfx_block"]

#: version stamped into every state struct (``abi``)
ABI_VERSION = 1
HEADER = pathlib.Path(__file__).resolve().parents[1] / "c" / "layout.h"
REGENERATE = "python -m firmware_py.targets.c_layout"
#: columns of a mission segment row (t0, x, y, z, psi, u, r, zdot: :mod:`firmware_py.guidance.reference`)
VEH_SEG_COLS = 8
#: c-fx32 regions of the int32 buffer W in order: constants, then the state [STATE0, STATE1) that reset zeroes
#: (the int64 buffer B is the accumulator scratch; the kernel plans, constants, are the int64 array K, at koff[])
FX_OFF = ("AY", "AU", "AQY", "AQU", "AM", "QC", "CONSTS", "THETA0", "FM", "FE", "FL", "FD", "FT", "FC", "FTH", "FB",
          "FZ", "FYD", "STATE0", "ZY", "ZU", "ZQY", "ZQU", "ZM", "PHI", "XR", "GPHI", "GX", "TMAT", "CVEC", "TC_AUG",
          "ZC", "THETA", "THETA_PREV", "UR", "YMR", "YPREV", "VPREV", "MI", "EI", "LI", "DI", "XI", "STATE1")
#: c-fx32 integer kernels (parameter blocks of the MatVec / Terms kernels of :mod:`.fixed`), in order
FX_KERNELS = ("Y", "U", "QY", "QU", "M", "X", "CTL", "GPHI", "GX", "T", "C", "PV", "YM")

# the struct members in order: (C type, names, comment); a string is a comment line, "T *" a pointer type
CF32_STATE = (
    ("int64_t", "tick input_rejects output_rejects gp_bound_hits sat_freezes adapt_ticks"),
    ("int32_t", "sat faults first abi"),
    ("int32_t", "n nf npar nm tc_hold sat_freeze gp_bound_on substeps", "dimensions and switches"),
    "single precision only (an M4F's FPU): outputs and per-tick scalars, limits, constants",
    ("float", "u u_raw x y_model track_err y_prev v_prev"),
    ("float", "u_min u_max gp_min_abs gp_sign", "limits and g_p bound"),
    ("float", "pstar0 tc_decay tc_gain decay_hi decay_lo h lam", "scalar constants (18 floats: pointers stay aligned)"),
    "constants (filled by the loader from the image), then the signals; in cf32_layout's order",
    ("float *", "f_phi f_gy_prev f_gy_now f_gu", "regressor filter 1/(p* q): nf x nf, nf, nf, nf"),
    ("float *", "q_phi q_gy_prev q_gy_now q_gu", "control-law filter 1/q: n x n, n, n, n"),
    ("float *", "m_phi m_g", "reference model: nm x nm, nm"),
    ("float *", "q_coef theta0", "n + 1, npar"),
    ("float *", "w_y w_u xq_y xq_u m phi"),
    ("float *", "tc_hi tc_lo tc_inc", "packed [T row-major, C], npar^2 + npar each"),
    ("float *", "t_used c_used", "held T (npar x npar) and C (npar)"),
    ("float *", "theta uh", "neuron outputs V = theta and inputs U"),
    ("float *", "chol tmp ystage theta_prev u_est_prev tmp_f"),
)
CFX_STATE = (
    ("int64_t", "tick input_rejects output_rejects gp_bound_hits sat_freezes adapt_ticks"),
    ("int64_t", "ovf_total", "sum of ovf[], refreshed every step (telemetry)"),
    ("int64_t", "ovf64", "implicit solve: int64 clamps (each also counted in ovf[])"),
    ("int64_t", "hi_w lo_w u_lo u_hi gp_min gp_sign hl_raw hl_frac"),
    "the word interface (cfx_step_q): fractions of the y, v, u quantizers (nearest, saturate at the word) and",
    "of y_model; the last step's words (u, u_raw: f_u; y_model, track_err: f_ym); u0_q: u's reset value",
    ("int32_t", "f_y f_v f_u f_ym"),
    ("int32_t", "u_q u_raw_q y_model_q track_err_q u0_q"),
    ("int32_t", "sat faults first abi n nf npar nm tc_hold sat_freeze gp_bound_on substeps"),
    ("int32_t", "off[CFX_NOFF] koff[CFX_NK] kanyl[CFX_NK]", "regions in W, kernels in K"),
    ("int32_t *", "W", "32-bit words: signals, coefficients, formats, LDL' factors"),
    ("int64_t *", "B", "accumulator scratch (64-bit)"),
    ("const int64_t *", "K", "kernel plans (64-bit shifts, half-LSBs, bounds): flash on a board"),
    ("int64_t *", "ovf", "OverflowCounters.counts (CFX_NSIG)"),
)
# "real" is the build's scalar type: float in veh_state_f32 (the f32 build: single precision only)
VEH_STATE = (
    "pulled parameters (written by firmware_py.vehicle.firmware.pull_params)",
    ("real", "ts kx ky kpsi kz r0 u_cmd_min u_cmd_max r_cmd_max zdot_cmd_max"),
    ("real", "surf_max rpm_min rpm_max spd_unit adp_min_speed"),
    ("real", "sns_speed sns_rate sns_pos sns_zmin sns_zmax sns_tilt sns_zdot"),
    ("real", "sns_acc sns_angacc sns_vel_tol sns_rate_tol sns_pos_tol sns_att_tol", "per-tick bounds"),
    ("real", "mission_t z_prev y_crs y_dep y_spd pad_r", "scalar state (pad_r: an even count of reals)"),
    "integer parameters and state (booleans 0/1)",
    ("int64_t", "zdot_mode wd_stale wd_recov wd_resume param_version rebuild_pending"),
    ("int64_t", "mode armed faults_active faults_latched tick mission_ticks mission_clock mission_index"),
    ("int64_t", "failsafe_from_mission bad_ticks good_ticks input_rejects stale_ticks watchdog_trips"),
    "have_z, z_age: a last accepted frame (sens) exists, ticks since it (the plausibility reference)",
    ("int64_t", "overflow_count adapting have_z z_age n_seg mission_kind abi"),
    "arrays in the build's real type: seg (n x VEH_SEG_COLS row-major), sens, ref (7), err (4), cmd (3), out,",
    "telemetry, |sensor| limits, sensor input, actuator output",
    ("real *", "seg sens ref err cmd out"),
    ("real *", "telemetry sns_lim sens_in act"),
    ("void *", "crs dep spd", "channel states (cf32_state* or cfx_state*)"),
)

# the integer shell of the fx32 build (vehicle_fx32.c, firmware_py.vehicle.control_fx): int32 words of the
# fractions of firmware_py.vehicle.fx_formats, int64 counters; the words' arrays inline, the segment table the caller's
VEH_STATE_FX = (
    "pulled parameters as words (firmware_py.vehicle.control_fx.pull_words)",
    ("int64_t", "ts_q40", "the tick Ts in Q40 (F_TS_HI): t = ticks Ts with one rounding, no drift"),
    ("int32_t", "kx_q ky_q kpsi_q kz_q r0_q u_cmd_min_q u_cmd_max_q r_cmd_max_q zdot_cmd_max_q"),
    ("int32_t", "surf_max_q rpm_min_q rpm_max_q spd_unit_q adp_min_speed_q sns_zmin_q sns_zmax_q sns_zdot_q"),
    ("int32_t", "sns_lim_q[VEH_N_SENS] sns_jrate_q[VEH_N_SENS] sns_jtol_q[VEH_N_SENS]",
     "|sensor| limits, per-tick bound rates and tolerances"),
    "integer parameters and state (booleans 0/1), as veh_state_f32",
    ("int64_t", "zdot_mode wd_stale wd_recov wd_resume param_version rebuild_pending"),
    ("int64_t", "mode armed faults_active faults_latched tick mission_ticks mission_clock mission_index"),
    ("int64_t", "failsafe_from_mission bad_ticks good_ticks input_rejects stale_ticks watchdog_trips"),
    ("int64_t", "overflow_count adapting have_z z_age n_seg mission_kind abi"),
    "word state: last accepted depth and the channels' measured outputs; the last usable frame, reference",
    "point, error posture, commands, outputs, guarded actuators, telemetry words and their fractions",
    ("int32_t", "z_prev_q y_crs_q y_dep_q y_spd_q"),
    ("int32_t", "sens_q[VEH_N_SENS] ref_q[7] err_q[4] cmd_q[3] out_q[VEH_N_ACT] act_q[VEH_N_ACT]"),
    ("int32_t", "telemetry_q[VEH_N_TELEM] tel_frac[VEH_N_TELEM]"),
    ("int32_t", "pad_w", "an even count of int32 before the pointers"),
    ("int32_t *", "seg_q", "segment table words (rows x VEH_SEG_COLS, fractions SEG_FRAC)"),
    ("void *", "crs dep spd", "channel states (cfx_state*)"),
)

_CTYPES = {"double": ctypes.c_double, "int64_t": ctypes.c_int64, "int32_t": ctypes.c_int32, "float": ctypes.c_float}
_COUNTS = {"CFX_NOFF": len(FX_OFF), "CFX_NK": len(FX_KERNELS), "VEH_N_SENS": len(SENSOR_FIELDS),
           "VEH_N_ACT": len(ACTUATOR_FIELDS), "VEH_N_TELEM": len(TELEMETRY_FIELDS)}


def _real(table, real: str):
    """The member table with the scalar type ``real`` put in for "real"."""
    return tuple(row if isinstance(row, str) else (row[0].replace("real", real), *row[1:]) for row in table)


def _fields(table) -> list:
    """ctypes ``_fields_`` of a member table (pointers as ``p_<name>`` addresses; strings are comments)."""
    out = []
    for ctype, names, *_ in (row for row in table if not isinstance(row, str)):
        base = None if ctype.endswith("*") else ctype
        for name in names.split():
            m = re.fullmatch(r"(\w+)(?:\[(\w+)\])?", name)
            n = m[2] and (_COUNTS[m[2]] if m[2] in _COUNTS else int(m[2]))
            out.append(("p_" + m[1], ctypes.c_void_p) if base is None
                       else (m[1], _CTYPES[base] * n if n else _CTYPES[base]))
    return out


def _struct(name: str, table) -> str:
    """The C typedef of a member table (one declaration a row, its comment behind it)."""
    lines = []
    for row in table:
        if isinstance(row, str):
            lines.append(f"    /* {row} */")
            continue
        ctype, names, *comment = row
        star = "*" if ctype.endswith("*") else ""
        decl = f"    {ctype.rstrip(' *')} " + ", ".join(star + n for n in names.split()) + ";"
        lines.append(decl + (f"{' ' * max(1, 60 - len(decl))}/* {comment[0]} */" if comment else ""))
    return "typedef struct {\n" + "\n".join(lines) + f"\n}} {name};"


class F32ChannelState(ctypes.Structure):
    """``cf32_state``; :func:`.c_channel.init_f32` adds ``theta`` (float32 view), ``overflow``, ``image``,
    ``target``, ``buf`` (the float buffer the arrays live in) and ``arrays`` ({name: float32 view})."""

    _fields_ = _fields(CF32_STATE)


class FxChannelState(ctypes.Structure):
    """``cfx_state``; :func:`.c_channel.init_fx32` adds ``theta`` (float64 view, computed in Python), ``theta_q``
    and ``theta_frac`` (the words and fractions), ``overflow`` (counts written
    by C), ``image``, ``target``, ``words`` (the int32 buffer W), ``buf`` (the int64 scratch B), ``plans`` (the
    int64 kernel plans K) and ``raw`` ({name: int32 view of W}: 'zy', 'zu', 'zqy', 'zqu', 'zm', 'phi', 't_mat',
    'c_vec', 'tc_aug', 'theta_raw', ...)."""

    _fields_ = _fields(CFX_STATE)


class VehicleCStateFx(ctypes.Structure):
    """``veh_state_fx``: the integer shell of the c-fx32 build (int32 words, int64 counters)."""

    _fields_ = _fields(VEH_STATE_FX)


class VehicleCStateF32(ctypes.Structure):
    """``veh_state_f32``: the single-precision shell of the c-f32 build (float scalars and arrays; an even count
    of floats before the int64 members, so no padding either)."""

    _fields_ = _fields(_real(VEH_STATE, "float"))


def _enum(comment: str, names, values=None, count: str | None = None) -> str:
    items = [f"{n} = {i if values is None else values[i]}" for i, n in enumerate(names)]
    items += [f"{count} = {len(names)}"] if count else []
    lines, cur = [], "   "
    for item in items:                    # wrapped at 116 columns
        if len(cur) + len(item) > 114:
            lines.append(cur)
            cur = "   "
        cur += f" {item},"
    return f"/* {comment} */\nenum {{\n" + "\n".join(lines + [cur[:-1]]) + "\n};\n"


def _c_names(prefix: str, names) -> list[str]:
    return [prefix + re.sub(r"\W", "_", n).upper() for n in names]


def vfx_block() -> str:
    """The integer shell's generated constants (vehicle_fx32.c): the static telemetry fractions
    (:data:`firmware_py.vehicle.control_fx.TEL_FRAC_STATIC`, an initializer in VEH_T_* order), delimited."""
    from ..vehicle.control_fx import TEL_FRAC_STATIC
    body = ", ".join(str(f) for f in TEL_FRAC_STATIC)
    lines = ["/* ---- fx32 integer shell (firmware_py.vehicle.control_fx) ---- */",
             "/* telemetry fractions that do not depend on the channel images (VEH_T_* order) */",
             "#define VFX_TEL_FRAC_INIT { \\"]
    while body:
        cut = body.rfind(", ", 0, 110) if len(body) > 110 else len(body)
        lines.append("    " + body[:cut] + ("," if cut < len(body) else "") + " \\")
        body = body[cut + 2:] if cut < len(body) else ""
    lines += ["}", "/* ---- end of the fx32 integer shell ---- */"]
    return "\n".join(lines) + "\n"


def fx_formats_block() -> str:
    """The ``#define`` block of the fx32 build's fraction lengths (:mod:`firmware_py.vehicle.fx_formats`: FX_F_*)
    and of the segment table's column fractions (:data:`firmware_py.guidance.fx.SEG_FRAC`: FX_SEG_F_*, and
    FX_SEG_FRAC_INIT, an initializer in column order), delimited for the header."""
    from ..guidance.fx import SEG_FRAC
    from ..guidance.reference import SEG_COLS
    from ..vehicle import fx_formats
    names = [n for n in fx_formats.__all__ if n.startswith("F_")]
    lines = ["/* ---- fx32 fraction lengths (firmware_py.vehicle.fx_formats; guidance/fx.py SEG_FRAC) ---- */"]
    lines += [f"#define FX_{n} {getattr(fx_formats, n)}" for n in names]
    lines += [f"#define FX_SEG_F_{c.upper()} {f}" for c, f in zip(SEG_COLS, SEG_FRAC)]
    lines += ["#define FX_SEG_FRAC_INIT {" + ", ".join(str(f) for f in SEG_FRAC) + "}",
              "/* ---- end of the fx32 fraction lengths ---- */"]
    return "\n".join(lines) + "\n"


def _fw_api_text() -> str:
    """The standalone firmware's API block of layout.h: fw.h's enums and the fx32 build's word formats."""
    def frac_list(fr):
        return ", ".join(str(f) for f in fr)
    return f"""\
/* ---- the standalone firmware API (fw.h; firmware_py/targets/fw_api.py, firmware_py/params.py) ---- */
#define FW_MAGIC 0x{FW_MAGIC:08X}u
#define FW_IMAGE_VERSION {FW_IMAGE_VERSION}
{_enum("fw_image.build", _c_names("FW_BUILD_ID_", FW_BUILDS), [k + 1 for k in range(len(FW_BUILDS))])}
{_enum("fw_command codes", _c_names("FW_CMD_", FW_COMMANDS))}
{_enum("fw_command refusals (0 = accepted)", _c_names("FW_R_", FW_REFUSALS), [k + 1 for k in range(len(FW_REFUSALS))])}
{_enum("fw_init errors (0 = ok)", _c_names("FW_E_", FW_ERRORS), [k + 1 for k in range(len(FW_ERRORS))])}
{_enum("parameter indices (firmware_py.params.PARAMS)", _c_names("FW_P_", [p.name for p in PARAMS]),
       count="FW_N_PARAMS")}
/* the fx32 build's word formats at fw_step (firmware_py.vehicle.fx_formats): fraction bits per VEH_S_* / VEH_A_* */
#define FW_SENSOR_FRAC {{ {frac_list(SENSOR_FRAC)} }}
#define FW_ACTUATOR_FRAC {{ {frac_list(ACTUATOR_FRAC)} }}
"""


def header_text() -> str:
    """The text of :file:`firmware_py/c/layout.h` for the current Python tables."""
    i = {n: k for k, n in enumerate(TELEMETRY_FIELDS)}
    stride = i["dep_h1"] - i["crs_h1"]
    if any(i["dep" + n[3:]] - i[n] != stride or i["spd" + n[3:]] - i[n] != 2 * stride
           for n in TELEMETRY_FIELDS if n.startswith("crs_")):
        raise ValueError("the channels' telemetry blocks differ: vehicle.c indexes them with one stride")
    # "m" (reference-model state) and "M" (implicit-solve matrix) differ in case only: the lower one gets a "_"
    sig = [n + ("_" if s != s.upper() and [t.upper() for t in SIGNALS].count(s.upper()) > 1 else "")
           for n, s in zip(_c_names("CFX_SIG_", SIGNALS), SIGNALS)]
    faults = [f for f in Fault if int(f)]
    return f"""\
/* layout.h: GENERATED by `{REGENERATE}` from the Python tables of
 * firmware_py/targets/c_layout.py and the modules it reads. DO NOT EDIT: change the tables and regenerate
 * (tests/test_c_layout.py checks that this file is current).
 * The ctypes mirrors F32ChannelState, FxChannelState, VehicleCStateFx and VehicleCStateF32 are built from the
 * same tables. */
#ifndef HOPFIELD_AUV_LAYOUT_H
#define HOPFIELD_AUV_LAYOUT_H

#include <stdint.h>

#define HA_ABI_VERSION {ABI_VERSION}
#define DAC_FAULT_INPUT {FAULT_INPUT}       /* channel fault bits (firmware_py.dac.channel) */
#define DAC_FAULT_OUTPUT {FAULT_OUTPUT}
#define VEH_KIND_WAYPOINTS {KIND_WAYPOINTS}    /* firmware_py.vehicle.mission */
#define VEH_SEG_COLS {VEH_SEG_COLS}          /* mission segment row: t0 x y z psi u r zdot */
#define VEH_T_CH_STRIDE {stride}       /* telemetry: crs_*, dep_*, spd_* blocks, one after the other */
#define CFX_GUARD {_GUARD}            /* accumulator fraction bits below the output LSB (implicit solve) */

{fx_formats_block()}
{_enum("vehicle modes (firmware_py.vehicle.firmware.Mode)", _c_names("VEH_", [m.name for m in Mode]),
       [int(m) for m in Mode])}
{_enum("fault bits (firmware_py.vehicle.firmware.Fault)", _c_names("VEH_F_", [f.name for f in faults]),
       [int(f) for f in faults])}
{_enum("sensor vector (SENSOR_FIELDS)", _c_names("VEH_S_", SENSOR_FIELDS), count="VEH_N_SENS")}
{_enum("actuator vector (ACTUATOR_FIELDS)", _c_names("VEH_A_", ACTUATOR_FIELDS), count="VEH_N_ACT")}
{_enum("telemetry vector (TELEMETRY_FIELDS)", _c_names("VEH_T_", TELEMETRY_FIELDS), count="VEH_N_TELEM")}
{_enum("c-fx32 overflow counter of each signal (firmware_py.targets.float_channel.SIGNALS)", sig,
       count="CFX_NSIG")}
{_enum("c-fx32 buffer regions (c_layout.FX_OFF)", _c_names("CFX_", FX_OFF), count="CFX_NOFF")}
{_enum("c-fx32 kernels (c_layout.FX_KERNELS)", _c_names("CFX_K_", FX_KERNELS), count="CFX_NK")}
/* c-f32 channel state (channel_f32.h); its arrays point into one float buffer (cf32_layout) */
{_struct("cf32_state", CF32_STATE)}

/* c-fx32 channel state (channel_fx.h); the words live in W at the offsets off[], the kernel plans in K at koff[] */
{_struct("cfx_state", CFX_STATE)}

{vfx_block()}
/* vehicle state of the fx32 build (vehicle.h): the integer shell (words of fx_formats' fractions) */
{_struct("veh_state_fx", VEH_STATE_FX)}

/* vehicle state of the f32 build (vehicle.h): the shell in single precision only */
{_struct("veh_state_f32", _real(VEH_STATE, "float"))}

{_fw_api_text()}
#endif
"""


if __name__ == "__main__":
    if not HEADER.exists() or HEADER.read_text() != header_text():
        HEADER.write_text(header_text())
        print(f"{HEADER}: written")
