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

__all__ = ["NATIVE_TARGETS", "NativeBuildError", "channel_module", "library_path", "CFLAGS",
           "F32ChannelState", "init_f32", "reset_f32", "step_f32", "FAULT_INPUT", "FAULT_OUTPUT"]

#: targets this module provides
NATIVE_TARGETS = ("c-f32",)
#: compiler flags (part of the cache key)
CFLAGS = ("-O2", "-std=c99", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared")
_SRC_DIR = pathlib.Path(__file__).resolve().parents[1] / "c"
_SOURCES = ("channel_f32.c",)
_HEADERS = ("channel_f32.h",)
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
    global _LIB, _STEP_F32
    if _LIB is None:
        lib = ctypes.CDLL(str(library_path()))
        lib.cf32_sizeof.argtypes = []
        lib.cf32_sizeof.restype = ctypes.c_int64
        lib.cf32_layout.argtypes = [ctypes.POINTER(F32ChannelState), ctypes.c_void_p]
        lib.cf32_layout.restype = ctypes.c_int64
        lib.cf32_reset.argtypes = [ctypes.POINTER(F32ChannelState)]
        lib.cf32_reset.restype = None
        lib.cf32_step.argtypes = [ctypes.POINTER(F32ChannelState), ctypes.c_double, ctypes.c_double, ctypes.c_int]
        lib.cf32_step.restype = ctypes.c_double
        if lib.cf32_sizeof() != ctypes.sizeof(F32ChannelState):
            raise NativeBuildError(f"cf32_state is {lib.cf32_sizeof()} bytes in C, {ctypes.sizeof(F32ChannelState)} "
                                   "in the ctypes mirror: channel_f32.h and native.py disagree")
        _STEP_F32 = lib.cf32_step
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


_MODULES = {"c-f32": _ChannelModule("c-f32", init_f32, reset_f32, step_f32)}


def channel_module(target: str):
    """The channel module of a native target ('c-f32')."""
    try:
        return _MODULES[target]
    except KeyError:
        raise ValueError(f"native targets are {', '.join(NATIVE_TARGETS)}, not {target!r}") from None
