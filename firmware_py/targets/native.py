"""Native targets: the channel step code compiled from C (``firmware_py/c/``) and called through ctypes.

``c-f32``: :file:`channel_f32.c`, the ``f32`` target's algorithm and arithmetic (float32 arrays, double-word
T and C, implicit Hopfield network with a linear neuron, g_p bound, sat-freeze) operation by operation, for
the per-tick cost of an MCU instead of ~80 numpy calls. It implements what the vehicle images configure;
other configurations (RLS, the exact/Euler/RK4/RKF45 networks, non-linear neurons) are a ValueError at init.

Build: the C sources are compiled once with ``gcc -O2 -std=c99 -ffp-contract=off`` (no fused multiply-add:
the error-free transforms of the double-word weight filter need plain IEEE rounding; never -ffast-math) into
a cache directory (``$HOPFIELD_AUV_CACHE``, else ``$XDG_CACHE_HOME/hopfield-auv``, else
``~/.cache/hopfield-auv``), one shared object per hash of sources, flags and platform, written to a temporary
name and renamed atomically. ``$CC`` overrides the compiler (default ``gcc``); a missing compiler is a
:class:`NativeBuildError` that names it.

The state is a :class:`ctypes.Structure` mirroring ``cf32_state`` of :file:`channel_f32.h`: the scalar outputs
and counters the vehicle reads (``u``, ``u_raw``, ``x``, ``y_model``, ``track_err``, ``sat``, ``faults``,
``input_rejects``, ``output_rejects``, ``gp_bound_hits``, ``sat_freezes``, ``adapt_ticks``, ``tick``) are its
fields (writing ``state.u`` writes the C state), ``theta`` is a float32 numpy view on the C buffer, and
``overflow`` an always-zero :class:`fixedpoint.OverflowCounters` (IEEE floats do not saturate).

Vehicle shell: for a c-f32 / c-fx32 vehicle image ``vehicle.init`` returns a :class:`NativeVehicleState`, whose
step (:func:`step_vehicle`) is :file:`vehicle.c`, the whole of :func:`firmware_py.vehicle.firmware.step`
(sensor check, watchdog, depth rate, modes, reference point, path follower, the three C channel steps called
directly, output guard, telemetry) in one ctypes call: measured 2.3 us (c-f32) and 3.3 us (c-fx32) per vehicle
step against 20-22 us for the Python shell around the same channels, bit-identical actuators and telemetry
(tests/test_native_vehicle.py). The parameter-version check stays in Python before the call; commands, reset,
parameter pull and mission upload are the Python code working on properties of the C struct.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import pathlib
import platform
import shutil
import subprocess
import tempfile

import numpy as np

from fixedpoint import OverflowCounters

from ..dac.channel import FAULT_INPUT, FAULT_OUTPUT
from .float_channel import SIGNALS
from .registry import target_names

__all__ = ["NATIVE_TARGETS", "NativeBuildError", "channel_module", "library_path", "CFLAGS",
           "F32ChannelState", "init_f32", "reset_f32", "step_f32", "FxChannelState", "init_fx32", "reset_fx32",
           "step_fx32", "FAULT_INPUT", "FAULT_OUTPUT", "VehicleCState", "NativeVehicleState", "step_vehicle",
           "vehicle_helpers"]

#: targets this module provides
NATIVE_TARGETS = target_names(native=True)
#: compiler flags (part of the cache key)
CFLAGS = ("-O2", "-std=c99", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared")
_SRC_DIR = pathlib.Path(__file__).resolve().parents[1] / "c"
_SOURCES = ("channel_f32.c", "channel_fx32.c", "vehicle.c")
_HEADERS = ("channel_f32.h", "channel_fx.h", "vehicle.h")
_ABI_VERSION = 1


class NativeBuildError(RuntimeError):
    """The C step code could not be compiled or loaded (no compiler, compile error)."""


def _cache_dir() -> pathlib.Path:
    env = os.environ.get("HOPFIELD_AUV_CACHE")
    if env:
        return pathlib.Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = pathlib.Path(xdg) if xdg else pathlib.Path.home() / ".cache"
    return base / "hopfield-auv"


def _key(cc: str) -> str:
    h = hashlib.sha256()
    for name in _SOURCES + _HEADERS:
        h.update(name.encode())
        h.update((_SRC_DIR / name).read_bytes())
    h.update(" ".join(CFLAGS).encode())
    h.update(cc.encode())
    h.update(platform.machine().encode())
    h.update(platform.system().encode())
    return h.hexdigest()[:20]


def library_path(build: bool = True) -> pathlib.Path:
    """Path of the compiled shared object (compiled first if absent and ``build``).

    Raises
    ------
    NativeBuildError
        No compiler on PATH, or the compilation failed (its stderr in the message).
    """
    cc = os.environ.get("CC", "gcc")
    out_dir = _cache_dir() / "native"
    lib = out_dir / f"hopfield_channel_{_key(cc)}.so"
    if lib.exists() or not build:
        return lib
    exe = shutil.which(cc)
    if exe is None:
        raise NativeBuildError(f"the c-f32 target compiles C step code and needs a C compiler: {cc!r} not found "
                               "on PATH (install gcc, or set CC)")
    out_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=lib.stem + ".", suffix=".tmp.so", dir=out_dir)
    os.close(fd)
    cmd = [exe, *CFLAGS, "-I", str(_SRC_DIR), "-o", tmp, *[str(_SRC_DIR / s) for s in _SOURCES], "-lm"]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            raise NativeBuildError(f"{cc} failed ({r.returncode}) building the C step code: {r.stderr.strip()}")
        os.replace(tmp, lib)          # atomic: concurrent builders leave one complete file
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return lib


_LIB = None


def _lib():
    global _LIB, _STEP_F32, _STEP_FX
    if _LIB is None:
        lib = ctypes.CDLL(str(library_path()))
        for prefix, struct, header in (("cf32", F32ChannelState, "channel_f32.h"), ("cfx", FxChannelState, "channel_fx.h")):
            ptr = ctypes.POINTER(struct)
            fn = lambda name: getattr(lib, f"{prefix}_{name}")  # noqa: E731 - init only
            fn("sizeof").argtypes, fn("sizeof").restype = [], ctypes.c_int64
            fn("reset").argtypes, fn("reset").restype = [ptr], None
            fn("step").argtypes = [ptr, ctypes.c_double, ctypes.c_double, ctypes.c_int]
            fn("step").restype = ctypes.c_double
            if fn("sizeof")() != ctypes.sizeof(struct):
                raise NativeBuildError(f"{prefix}_state is {fn('sizeof')()} bytes in C, {ctypes.sizeof(struct)} "
                                       f"in the ctypes mirror: {header} and native.py disagree")
        lib.cf32_layout.argtypes = [ctypes.POINTER(F32ChannelState), ctypes.c_void_p]
        lib.cf32_layout.restype = ctypes.c_int64
        lib.veh_sizeof.argtypes, lib.veh_sizeof.restype = [], ctypes.c_int64
        if lib.veh_sizeof() != ctypes.sizeof(VehicleCState):
            raise NativeBuildError(f"veh_state is {lib.veh_sizeof()} bytes in C, {ctypes.sizeof(VehicleCState)} "
                                   "in the ctypes mirror: vehicle.h and native.py disagree")
        for name in _VEH_STEPS.values():
            getattr(lib, name).argtypes = [ctypes.POINTER(VehicleCState), ctypes.c_int]
            getattr(lib, name).restype = None
        for name, nargs in (("veh_wrap_pi", 1), ("veh_py_hypot", 2)):
            getattr(lib, name).argtypes = [ctypes.c_double] * nargs
            getattr(lib, name).restype = ctypes.c_double
        _STEP_F32 = lib.cf32_step
        _STEP_FX = lib.cfx_step
        _LIB = lib
    return _LIB


_D, _I64, _I32, _F, _P = ctypes.c_double, ctypes.c_int64, ctypes.c_int32, ctypes.c_float, ctypes.c_void_p
_PTRS = ("f_phi", "f_gy_prev", "f_gy_now", "f_gu", "q_phi", "q_gy_prev", "q_gy_now", "q_gu", "m_phi", "m_g",
         "q_coef", "theta0", "w_y", "w_u", "xq_y", "xq_u", "m", "phi", "tc_hi", "tc_lo", "tc_inc", "t_used",
         "c_used", "theta", "uh", "chol", "tmp", "ystage", "theta_prev", "u_est_prev", "tmp_f")


class F32ChannelState(ctypes.Structure):
    """``cf32_state`` (same field order as :file:`channel_f32.h`); array fields are ``p_<name>`` addresses.

    Python attributes set by :func:`init_f32`: ``theta`` (float32 view), ``overflow``, ``image``, ``target``,
    ``buf`` (the float buffer the arrays live in) and ``arrays`` ({name: float32 view}).
    """

    _fields_ = ([(k, _D) for k in ("u", "u_raw", "x", "y_model", "track_err", "y_prev", "v_prev",
                                   "u_min", "u_max", "gp_min_abs", "gp_sign")]
                + [(k, _I64) for k in ("tick", "input_rejects", "output_rejects", "gp_bound_hits", "sat_freezes",
                                       "adapt_ticks")]
                + [(k, _I32) for k in ("sat", "faults", "first", "abi", "n", "nf", "npar", "nm", "tc_hold",
                                       "sat_freeze", "gp_bound_on", "substeps")]
                + [(k, _F) for k in ("pstar0", "tc_decay", "tc_gain", "decay_hi", "decay_lo", "h", "lam", "pad0")]
                + [("p_" + k, _P) for k in _PTRS])


def _channel_image(image):
    return getattr(image, "channel", image)


def _check_supported(im) -> None:
    spec = im.spec
    if spec.estimator != "hopfield":
        raise ValueError(f"c-f32 implements the Hopfield estimator only, not {spec.estimator!r}")
    if spec.integrator != "implicit":
        raise ValueError(f"c-f32 implements the implicit Hopfield integrator only (the vehicle default, "
                         f"ADP_INTEGRATOR 1), not {spec.integrator!r}")
    if spec.neuron != "linear":
        raise ValueError(f"c-f32 implements the linear neuron only, not {spec.neuron!r}")
    if int(spec.substeps) < 1 or int(spec.tc_hold_ticks) < 1:
        raise ValueError("c-f32 needs substeps >= 1 and tc_hold_ticks >= 1")
    if im.n_params != 2 * im.n_order + 1:
        raise ValueError(f"c-f32 expects 2 n + 1 parameters, got {im.n_params} for n = {im.n_order}")


def _split32(value: np.float32):
    # Dekker's split with 4097 (as firmware_py.dac.channel._split for float32)
    c = np.float32(4097.0) * value
    hi = c - (c - value)
    return np.float32(hi), np.float32(value - hi)


def init_f32(image) -> F32ChannelState:
    """Allocate a c-f32 channel for ``image`` (TargetImage of target 'c-f32', or a ChannelImage).

    Raises
    ------
    ValueError
        A configuration the C code does not implement (see :func:`_check_supported`).
    NativeBuildError
        The C code cannot be built.
    """
    im = _channel_image(image)
    _check_supported(im)
    lib = _lib()
    spec = im.spec
    st = F32ChannelState()
    st.abi = _ABI_VERSION
    n, nf, npar = im.n_order, im.n_filter, im.n_params
    st.n, st.nf, st.npar, st.nm = n, nf, npar, int(im.m_phi.shape[0])
    st.tc_hold = int(spec.tc_hold_ticks)
    st.sat_freeze = 1 if spec.sat_freeze else 0
    st.gp_bound_on = 1 if im.gp_bound_on else 0
    st.substeps = int(spec.substeps)
    st.u_min, st.u_max = float(spec.u_min), float(spec.u_max)
    st.gp_min_abs, st.gp_sign = float(im.gp_min_abs), float(im.gp_sign)
    f32 = np.float32
    st.pstar0 = float(f32(im.pstar0))
    decay = f32(im.tc_decay)
    st.tc_decay = float(decay)
    st.tc_gain = float(f32(im.tc_gain))
    dh, dl = _split32(decay)
    st.decay_hi, st.decay_lo = float(dh), float(dl)
    st.h = float(f32(float(spec.ts_s) / int(spec.substeps)))
    st.lam = float(f32(spec.lam))
    size = lib.cf32_layout(st, None)
    buf = np.zeros(size, dtype=np.float32)
    lib.cf32_layout(st, buf.ctypes.data)
    base = buf.ctypes.data
    shapes = {"f_phi": (nf, nf), "q_phi": (n, n), "m_phi": (st.nm, st.nm), "t_used": (npar, npar),
              "chol": (npar, npar)}
    sizes = {}
    names = list(_PTRS)
    addrs = [getattr(st, "p_" + k) for k in names] + [base + 4 * size]
    arrays = {}
    for i, k in enumerate(names):
        off, cnt = (addrs[i] - base) // 4, (addrs[i + 1] - addrs[i]) // 4
        sizes[k] = cnt
        view = buf[off:off + cnt]
        arrays[k] = view.reshape(shapes[k]) if k in shapes else view
    for k in ("f_phi", "f_gy_prev", "f_gy_now", "f_gu", "q_phi", "q_gy_prev", "q_gy_now", "q_gu", "m_phi", "m_g"):
        arrays[k][...] = np.asarray(getattr(im, k), dtype=np.float64).reshape(arrays[k].shape)
    arrays["q_coef"][...] = np.asarray(im.q, dtype=np.float64).ravel()
    arrays["theta0"][...] = np.asarray(im.theta0, dtype=np.float64)
    st.buf = buf
    st.arrays = arrays
    st.theta = arrays["theta"]
    st.image = image
    st.target = "c-f32"
    st.overflow = OverflowCounters(SIGNALS)
    st._ptr = ctypes.pointer(st)
    reset_f32(st)
    return st


def reset_f32(state: F32ChannelState) -> None:
    """Filters, T, C zero; theta = theta0; outputs and counters cleared (the reference reset)."""
    _LIB.cf32_reset(state._ptr)
    state.overflow.reset()


_STEP_F32 = None


def step_f32(state: F32ChannelState, y: float, v: float, adapt: bool = True) -> float:
    """One channel step in C (see :func:`firmware_py.dac.channel.step`); returns the saturated control."""
    return _STEP_F32(state, y, v, adapt)      # a Structure for a POINTER argtype: passed by reference, fastest


# ------------------------------------------------------------------------------------------------- c-fx32
#: offsets (channel_fx.h enum order); constants, then the state region [STATE0, STATE1) reset zeroes
_FX_OFF = ("AY", "AU", "AQY", "AQU", "AM", "QC", "CONSTS", "THETA0", "FM", "FE", "FL", "FD", "FT", "FC", "FTH", "FB",
           "FZ", "FYD", "STATE0", "ZY", "ZU", "ZQY", "ZQU", "ZM", "PHI", "XR", "GPHI", "GX", "TMAT", "CVEC", "TC_AUG",
           "ZC", "THETA", "THETA_PREV", "UR", "YMR", "YPREV", "VPREV", "MI", "EI", "LI", "DI", "XI", "ACC", "STATE1")
_FX_K = ("Y", "U", "QY", "QU", "M", "X", "CTL", "GPHI", "GX", "T", "C", "PV", "YM")
#: channel_fx.h's counter order
_FX_SIGNALS = ("y", "v", "u", "w_y", "w_u", "xq_y", "xq_u", "m", "x", "T", "C", "gphi", "gx", "dtheta", "theta",
               "u_raw", "pv", "y_model", "M", "E", "L", "D", "b", "z", "yd")


class FxChannelState(ctypes.Structure):
    """``cfx_state`` of :file:`channel_fx.h` (same field order).

    Python attributes set by :func:`init_fx32`: ``theta`` (float64 view), ``overflow`` (counts written by C),
    ``image``, ``target``, ``buf`` (the int64 buffer), ``raw`` ({name: int64 view}: 'zy', 'zu', 'zqy', 'zqu',
    'zm', 'phi', 't_mat', 'c_vec', 'tc_aug', 'theta_raw', ...).
    """

    _fields_ = ([(k, _D) for k in ("u", "u_raw", "x", "y_model", "track_err", "u_min", "u_max", "u_scale",
                                   "x_scale", "ym_scale", "q_big")]
                + [(k, _D * 3) for k in ("q_xbig", "q_hi_f", "q_lo_f")]
                + [(k, _I64) for k in ("tick", "input_rejects", "output_rejects", "gp_bound_hits", "sat_freezes",
                                       "adapt_ticks", "ovf_total", "hi_w", "lo_w", "u_lo", "u_hi", "gp_min",
                                       "gp_sign", "hl_raw", "hl_frac")]
                + [(k, _I64 * 3) for k in ("q_hi", "q_frac", "q_hi_exact")]
                + [(k, _I32) for k in ("sat", "faults", "first", "abi", "n", "nf", "npar", "nm", "tc_hold",
                                       "sat_freeze", "gp_bound_on", "substeps")]
                + [("off", _I64 * len(_FX_OFF)), ("koff", _I64 * len(_FX_K)), ("kanyl", _I64 * len(_FX_K))]
                + [(k, _P) for k in ("p_B", "p_ovf", "p_theta", "p_theta_scale")])


def _fin_data(fin):
    return [fin.r, fin.l, fin.half, np.broadcast_to(fin.pre_lo, fin.r.shape), np.broadcast_to(fin.pre_hi, fin.r.shape)]


def _kernel_data(k):
    """int64 parameter block of a MatVec or Terms kernel (the layout channel_fx32.c reads)."""
    if hasattr(k, "acc") and isinstance(k.sh, np.ndarray):          # MatVec
        parts = [k.sh, k.half] + _fin_data(k.fin)
    else:                                                           # Terms
        parts = []
        for sh, half in zip(k.sh, k.half):
            parts += [sh, half]
        parts += _fin_data(k.fin)
    return np.concatenate([np.ravel(np.asarray(a, np.int64)) for a in parts]), bool(k.fin.any_l)


def init_fx32(image) -> FxChannelState:
    """Allocate a c-fx32 channel for a TargetImage built by ``build_target_image(ch, 'c-fx32', ranges)``.

    The integer kernels' shifts and bounds are taken from the Python fixed-point channel built for the same
    image (:func:`firmware_py.targets.fixed.init`), so both run the same plan.

    Raises
    ------
    ValueError
        Not a fixed-point image, a word other than 32 bits, an integrator other than implicit, a
        saturation neuron.
    """
    from . import fixed
    if getattr(image, "kind", None) != "fixed":
        raise ValueError("c-fx32 needs a TargetImage built by build_target_image(..., 'c-fx32', ranges)")
    if image.word_bits != 32:
        raise ValueError(f"c-fx32 runs 32-bit words, not {image.word_bits}")
    if image.integrator != "implicit":
        raise ValueError(f"c-fx32 implements the implicit Hopfield integrator only, not {image.integrator!r}")
    if tuple(SIGNALS) != _FX_SIGNALS:
        raise ValueError("the overflow signal list changed: update channel_fx.h")
    ref = fixed.init(image)
    if ref.saturating:
        raise ValueError("c-fx32 implements the linear neuron only (no saturation neuron)")
    lib = _lib()
    st = FxChannelState()
    st.abi = _ABI_VERSION
    n, nf, npar, nm = ref.n, ref.nf, ref.npar, ref.nm
    st.n, st.nf, st.npar, st.nm = n, nf, npar, nm
    st.tc_hold, st.substeps = ref.tc_hold, ref.substeps
    st.sat_freeze, st.gp_bound_on = int(ref.sat_freeze), int(ref.gp_bound_on)
    st.u_min, st.u_max = ref.u_min, ref.u_max
    st.u_scale, st.x_scale, st.ym_scale = ref.u_scale, ref.x_scale, ref.ym_scale
    st.hi_w, st.lo_w = ref.hi_w, ref.lo_w
    st.u_lo, st.u_hi, st.gp_min, st.gp_sign = ref.u_lo, ref.u_hi, ref.gp_min, ref.gp_sign
    st.hl_raw, st.hl_frac = ref.hl_raw, ref.hl_frac
    qs = (ref.q_y, ref.q_v, ref.q_u)
    st.q_big = float(qs[0].c_big)
    for i, q in enumerate(qs):
        if q.rounding.name != "NEAREST" or q.overflow.name != "SATURATE" or float(q.c_big) != st.q_big:
            raise ValueError("c-fx32 quantizes inputs with nearest rounding and saturation only")
        st.q_xbig[i], st.q_hi_f[i], st.q_lo_f[i] = q.x_big, q.hi_f, q.lo_f
        st.q_hi[i], st.q_frac[i], st.q_hi_exact[i] = q.hi, q.fmt.frac_bits, int(q.hi_exact)
    blocks = {
        "AY": ref.Ay, "AU": ref.Au, "AQY": ref.Aqy, "AQU": ref.Aqu, "AM": ref.Am, "QC": ref.qc,
        "CONSTS": np.concatenate([ref.decay, ref.gain, ref.ngain, ref.pstar0]), "THETA0": ref.theta0_raw,
        "FM": ref.fM, "FE": ref.fE, "FL": ref.fL, "FD": ref.fD, "FT": ref.fT, "FC": ref.fC, "FTH": ref.fth,
        "FB": ref.fb, "FZ": ref.fz, "FYD": ref.fyd}
    sizes = {"STATE0": 0, "ZY": nf + 2, "ZU": nf + 1, "ZQY": n + 2, "ZQU": n + 1, "ZM": nm + 1, "PHI": npar, "XR": 1,
             "GPHI": npar, "GX": 1, "TMAT": npar * npar, "CVEC": npar, "TC_AUG": npar * (npar + 1), "ZC": npar,
             "THETA": npar, "THETA_PREV": npar, "UR": 1, "YMR": 1, "YPREV": 1, "VPREV": 1, "MI": npar * npar,
             "EI": npar * npar, "LI": npar * npar, "DI": npar, "XI": npar, "ACC": max(nf, npar * npar, nm, n, 1),
             "STATE1": 0}
    kdata = [_kernel_data(k) for k in (ref.mv_y, ref.mv_u, ref.mv_qy, ref.mv_qu, ref.mv_m, ref.mv_x, ref.mv_ctl,
                                       ref.k_gphi, ref.k_gx, ref.k_T, ref.k_C, ref.k_pv, ref.k_ym)]
    flat = {k: np.ravel(np.asarray(v, np.int64)) for k, v in blocks.items()}
    total = sum(a.size for a in flat.values()) + sum(sizes.values()) + sum(d.size for d, _ in kdata)
    buf = np.zeros(total, np.int64)
    off = 0
    views = {}
    for i, name in enumerate(_FX_OFF):
        cnt = flat[name].size if name in flat else sizes[name]
        st.off[i] = off
        views[name] = buf[off:off + cnt]
        if name in flat:
            views[name][...] = flat[name]
        off += cnt
    for i, (d, any_l) in enumerate(kdata):
        st.koff[i] = off
        st.kanyl[i] = int(any_l)
        buf[off:off + d.size] = d
        off += d.size
    assert off == total
    theta = np.zeros(npar)
    theta_scale = np.array(ref.theta_scale, np.float64)
    overflow = OverflowCounters(SIGNALS)
    st.p_B, st.p_ovf = buf.ctypes.data, overflow.counts.ctypes.data
    st.p_theta, st.p_theta_scale = theta.ctypes.data, theta_scale.ctypes.data
    st.buf, st.theta, st.theta_scale, st.overflow = buf, theta, theta_scale, overflow
    st.raw = {"zy": views["ZY"], "zu": views["ZU"], "zqy": views["ZQY"], "zqu": views["ZQU"], "zm": views["ZM"],
              "phi": views["PHI"], "t_mat": views["TMAT"].reshape(npar, npar), "c_vec": views["CVEC"],
              "tc_aug": views["TC_AUG"].reshape(npar, npar + 1), "theta_raw": views["THETA"], "xr": views["XR"],
              "y_prev": views["YPREV"], "v_prev": views["VPREV"], "ur": views["UR"], "ymr": views["YMR"]}
    st.image = image
    st.target = "c-fx32"
    reset_fx32(st)
    return st


def reset_fx32(state: FxChannelState) -> None:
    """Filters, T and C to zero; theta to theta0 (raw); outputs and overflow counters cleared."""
    _LIB.cfx_reset(state)
    state.overflow.reset()
    state.ovf_total = 0


_STEP_FX = None


def step_fx32(state: FxChannelState, y: float, v: float, adapt: bool = True) -> float:
    """One fixed-point channel step in C (see :func:`firmware_py.targets.fixed.step`); returns u (float)."""
    return _STEP_FX(state, y, v, adapt)


class _ChannelModule:
    """A target's channel module: ``init``, ``reset``, ``step``, ``FAULT_INPUT``, ``FAULT_OUTPUT``, ``TARGET``."""

    FAULT_INPUT = FAULT_INPUT
    FAULT_OUTPUT = FAULT_OUTPUT

    def __init__(self, target, init, reset, step):
        self.TARGET = target
        self.init = init
        self.reset = reset
        self.step = step

    def __repr__(self):
        return f"<native channel module {self.TARGET!r}>"


_MODULES = {"c-f32": _ChannelModule("c-f32", init_f32, reset_f32, step_f32),
            "c-fx32": _ChannelModule("c-fx32", init_fx32, reset_fx32, step_fx32)}


def channel_module(target: str):
    """The channel module of a native target ('c-f32', 'c-fx32')."""
    try:
        return _MODULES[target]
    except KeyError:
        raise ValueError(f"native targets are {', '.join(NATIVE_TARGETS)}, not {target!r}") from None


# ------------------------------------------------------------------------------------------ vehicle shell
#: veh_state fields of vehicle.h, in order: doubles, then int64 (booleans 0/1), then the array pointers
_VEH_D = ("ts", "kx", "ky", "kpsi", "kz", "r0", "u_cmd_min", "u_cmd_max", "r_cmd_max", "zdot_cmd_max",
          "surf_max", "rpm_min", "rpm_max", "spd_unit", "adp_min_speed",
          "sns_speed", "sns_rate", "sns_pos", "sns_zmin", "sns_zmax", "sns_tilt", "sns_zdot",
          "sns_acc", "sns_angacc", "sns_vel_tol", "sns_rate_tol", "sns_pos_tol", "sns_att_tol",
          "mission_t", "z_prev", "y_crs", "y_dep", "y_spd")
_VEH_I = ("zdot_mode", "wd_stale", "wd_recov", "wd_resume", "param_version", "rebuild_pending",
          "mode", "armed", "faults_active", "faults_latched", "tick", "mission_ticks", "mission_clock",
          "mission_index", "failsafe_from_mission", "bad_ticks", "good_ticks", "input_rejects", "stale_ticks",
          "watchdog_trips", "overflow_count", "adapting", "have_z", "z_age", "n_seg", "mission_kind", "abi")
#: the VehicleState attributes that are booleans in the Python shell
_VEH_BOOL = ("wd_resume", "rebuild_pending", "armed", "mission_clock", "failsafe_from_mission", "adapting", "have_z")
#: arrays the C step reads or writes: attribute -> (pointer field, dtype: None = the image's)
_VEH_ARRAYS = {"seg": ("p_seg", None), "sens": ("p_sens", None), "ref": ("p_ref", None), "err": ("p_err", None),
               "cmd": ("p_cmd", None), "out": ("p_out", None), "telemetry": ("p_telemetry", np.float64),
               "sns_lim": ("p_sns_lim", np.float64), "_sin": ("p_sens_in", np.float64),
               "_act": ("p_act", np.float64)}
_VEH_CHANNELS = {"crs": "p_crs", "dep": "p_dep", "spd": "p_spd"}
#: C entry point per (channel build, array dtype)
_VEH_STEPS = {("c-f32", np.float32): "vf32f_step", ("c-f32", np.float64): "vf32d_step",
              ("c-fx32", np.float64): "vfxd_step"}


class VehicleCState(ctypes.Structure):
    """``veh_state`` of :file:`vehicle.h` (same field order)."""

    _fields_ = ([(k, _D) for k in _VEH_D] + [(k, _I64) for k in _VEH_I]
                + [(f, _P) for f, _ in _VEH_ARRAYS.values()] + [(f, _P) for f in _VEH_CHANNELS.values()])


def _scalar_property(name, conv):
    if conv is None:
        def fget(self):
            return getattr(self._c, name)
    else:
        def fget(self):
            return conv(getattr(self._c, name))

    def fset(self, value):
        setattr(self._c, name, value)
    return property(fget, fset, doc=f"``{name}`` (in the C state)")


def _array_property(name, field, dtype):
    key = "_arr_" + name

    def fget(self):
        return self.__dict__[key]

    def fset(self, a):
        want = self.dtype if dtype is None else dtype
        if not isinstance(a, np.ndarray) or a.dtype != want or not a.flags.c_contiguous or not a.flags.writeable:
            raise TypeError(f"{name}: the C shell needs a writeable C-contiguous {np.dtype(want)} array")
        self.__dict__[key] = a            # keeps the buffer alive while C points into it
        setattr(self._c, field, a.ctypes.data)
    return property(fget, fset, doc=f"``{name}`` array (the C state points into it)")


def _channel_property(name, field):
    key = "_chan_" + name

    def fget(self):
        return self.__dict__[key]

    def fset(self, c):
        if not isinstance(c, self._chan_type):
            raise TypeError(f"{name}: a {self._chan_type.__name__} channel state is needed, got {type(c).__name__}")
        self.__dict__[key] = c
        setattr(self._c, field, ctypes.addressof(c))
    return property(fget, fset, doc=f"``{name}`` channel state (the C state points to it)")


def _vehicle_base():
    from ..vehicle.firmware import VehicleState
    return VehicleState


class NativeVehicleState(_vehicle_base()):
    """The vehicle firmware state whose step runs in C (:file:`vehicle.c`) in one ctypes call.

    A :class:`~firmware_py.vehicle.firmware.VehicleState` whose scalar attributes (mode, armed, faults,
    counters, watchdog counts, mission clock, depth-rate memory, pulled parameters) are properties on the
    :class:`VehicleCState` struct (same Python types as the Python shell: ``mode`` a ``Mode``, booleans
    ``bool``), whose arrays (``seg``, ``sens``, ``ref``, ``err``, ``cmd``, ``out``, ``telemetry``,
    ``sns_lim``) and channel states (``crs``, ``dep``, ``spd``) the struct points to (assigning one rebinds
    the pointer: :func:`~firmware_py.vehicle.firmware.apply_params` rebuilding channels keeps working).
    Everything else (commands, reset, parameter pull, mission upload) is the Python code, unchanged.
    """

    def __init__(self, image, params=None):
        target = image.target
        dt = np.dtype(image.dtype).type
        if (target, dt) not in _VEH_STEPS:
            raise ValueError(f"the C vehicle shell runs c-f32 images (float32 or float64 arrays) and c-fx32 images "
                             f"(float64 arrays), not {target!r} with {np.dtype(image.dtype)}")
        from ..vehicle.firmware import TELEMETRY_FIELDS, SENSOR_FIELDS, ACTUATOR_FIELDS
        if (len(TELEMETRY_FIELDS), len(SENSOR_FIELDS), len(ACTUATOR_FIELDS)) != (66, 14, 5):
            raise ValueError("the telemetry/sensor/actuator layout changed: update vehicle.c")
        lib = _lib()
        self.__dict__["_c"] = VehicleCState()
        self._c.abi = 1
        self.__dict__["_chan_type"] = F32ChannelState if target == "c-f32" else FxChannelState
        self._sin = np.zeros(14)
        self._act = np.zeros(5)
        self._cstep = getattr(lib, _VEH_STEPS[(target, dt)])
        super().__init__(image, params)
        for c in self.ch.values():
            if len(c.theta) != 3:
                raise ValueError(f"the C vehicle shell's telemetry holds 3 parameters per channel, not {len(c.theta)}")
        self.native_step = step_vehicle


for _n in _VEH_D + _VEH_I:
    if _n == "abi":
        continue
    setattr(NativeVehicleState, _n, _scalar_property(_n, bool if _n in _VEH_BOOL else None))


def _mode_property():
    from ..vehicle.firmware import Mode
    modes = tuple(Mode)

    def fget(self):
        return modes[self._c.mode]

    def fset(self, value):
        self._c.mode = int(value)
    return property(fget, fset, doc="``mode`` (a Mode; in the C state)")


NativeVehicleState.mode = _mode_property()
for _n, (_f, _dt) in _VEH_ARRAYS.items():
    setattr(NativeVehicleState, _n, _array_property(_n, _f, _dt))
for _n, _f in _VEH_CHANNELS.items():
    setattr(NativeVehicleState, _n, _channel_property(_n, _f))
del _n, _f, _dt


def step_vehicle(state: NativeVehicleState, sensors, fresh: bool, actuators_out) -> None:
    """:func:`firmware_py.vehicle.firmware.step` of a :class:`NativeVehicleState`: the parameter-version check
    here, then the whole step in C (``sensors`` copied into the state's input buffer when ``fresh``, the
    guarded actuator outputs copied into ``actuators_out``)."""
    c = state._c
    if state.params.version != c.param_version:
        state._pull_params()
    if fresh:
        state._sin[...] = sensors
        state._cstep(c, 1)
    else:
        state._cstep(c, 0)
    actuators_out[...] = state._act


def vehicle_helpers():
    """(wrap_pi, hypot) of :file:`vehicle.c` as Python callables (for the tests)."""
    lib = _lib()
    return lib.veh_wrap_pi, lib.veh_py_hypot
