"""The C step code's build: ``firmware_py/c/`` compiled with gcc into a cache and loaded with ctypes, once.

Flags ``-O2 -std=c99 -ffp-contract=off``: no fused multiply-add (the error-free transforms of the double-word
weight filter need plain IEEE rounding; never -ffast-math). Cache: ``$HOPFIELD_AUV_CACHE``, else
``$XDG_CACHE_HOME/hopfield-auv``, else ``~/.cache/hopfield-auv``; one shared object per hash of sources,
headers (the generated :file:`layout.h` too), flags and platform, renamed into place atomically. ``$CC``
overrides the compiler (default ``gcc``); a missing one is a :class:`NativeBuildError` that names it.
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

from . import c_layout
from .c_layout import F32ChannelState, FxChannelState, VehicleCStateF32, VehicleCStateFx

__all__ = ["CFLAGS", "NativeBuildError", "library_path", "lib", "VEHICLE_STEPS"]

#: compiler flags (part of the cache key)
CFLAGS = ("-O2", "-std=c99", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared")
SRC_DIR = pathlib.Path(__file__).resolve().parents[1] / "c"
_SOURCES = ("channel_f32.c", "channel_fx32.c", "fw_math.c", "vehicle.c", "guidance_fx.c", "vehicle_fx32.c")
_HEADERS = ("layout.h", "channel_f32.h", "channel_fx.h", "fw_math.h", "vehicle.h", "fw_fx.h", "guidance_fx.h")
#: the vehicle step entry points: the f32 build (vehicle.c, veh_state_f32) and the fx32 build (vehicle_fx32.c,
#: veh_state_fx, integer only)
VEHICLE_STEPS = ("vf32f_step", "vfx_step")


class NativeBuildError(RuntimeError):
    """The C step code could not be compiled or loaded (no compiler, compile error, stale layout.h)."""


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
        h.update((SRC_DIR / name).read_bytes())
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
    path = out_dir / f"hopfield_channel_{_key(cc)}.so"
    if path.exists() or not build:
        return path
    exe = shutil.which(cc)
    if exe is None:
        raise NativeBuildError(f"the c-f32 target compiles C step code and needs a C compiler: {cc!r} not found "
                               "on PATH (install gcc, or set CC)")
    out_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.stem + ".", suffix=".tmp.so", dir=out_dir)
    os.close(fd)
    cmd = [exe, *CFLAGS, "-I", str(SRC_DIR), "-o", tmp, *[str(SRC_DIR / s) for s in _SOURCES], "-lm"]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            raise NativeBuildError(f"{cc} failed ({r.returncode}) building the C step code: {r.stderr.strip()}")
        os.replace(tmp, path)          # atomic: concurrent builders leave one complete file
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


_LIB = None


def _check_size(name: str, c_size: int, struct) -> None:
    if c_size != ctypes.sizeof(struct):
        raise NativeBuildError(f"{name} is {c_size} bytes in C, {ctypes.sizeof(struct)} in the ctypes mirror "
                               f"({struct.__name__}): regenerate layout.h with `{c_layout.REGENERATE}`")


def lib() -> ctypes.CDLL:
    """The loaded C library with its entry points declared (built and loaded on the first call).

    Raises
    ------
    NativeBuildError
        The C code cannot be built, or the committed :file:`layout.h` is not the one the Python tables give.
    """
    global _LIB
    if _LIB is None:
        if (SRC_DIR / "layout.h").read_text() != c_layout.header_text():
            raise NativeBuildError(f"firmware_py/c/layout.h is stale (the Python layout tables changed): "
                                   f"regenerate it with `{c_layout.REGENERATE}`")
        cdll = ctypes.CDLL(str(library_path()))
        # cf32_step is float in and out (single precision only); the c-fx32 channel is integer only (words)
        i32, pfx = ctypes.c_int32, ctypes.POINTER(FxChannelState)
        for prefix, struct in (("cf32", F32ChannelState), ("cfx", FxChannelState)):
            ptr = ctypes.POINTER(struct)
            fn = lambda name: getattr(cdll, f"{prefix}_{name}")  # noqa: E731 - init only
            fn("sizeof").argtypes, fn("sizeof").restype = [], ctypes.c_int64
            fn("reset").argtypes, fn("reset").restype = [ptr], None
            _check_size(f"{prefix}_state", fn("sizeof")(), struct)
        cdll.cf32_step.argtypes = [ctypes.POINTER(F32ChannelState), ctypes.c_float, ctypes.c_float, ctypes.c_int]
        cdll.cf32_step.restype = ctypes.c_float
        cdll.cfx_step_q.argtypes = [pfx, i32, ctypes.c_int, i32, ctypes.c_int, ctypes.c_int, ctypes.c_int]
        cdll.cfx_step_q.restype = i32
        cdll.cfx_set_u_q.argtypes, cdll.cfx_set_u_q.restype = [pfx, i32, ctypes.c_int], None
        cdll.cf32_layout.argtypes = [ctypes.POINTER(F32ChannelState), ctypes.c_void_p]
        cdll.cf32_layout.restype = ctypes.c_int64
        cdll.veh_sizeof_f32.argtypes, cdll.veh_sizeof_f32.restype = [], ctypes.c_int64
        _check_size("veh_state_f32", cdll.veh_sizeof_f32(), VehicleCStateF32)
        cdll.vf32f_step.argtypes, cdll.vf32f_step.restype = [ctypes.POINTER(VehicleCStateF32), ctypes.c_int], None
        cdll.veh_sizeof_fx.argtypes, cdll.veh_sizeof_fx.restype = [], ctypes.c_int64
        _check_size("veh_state_fx", cdll.veh_sizeof_fx(), VehicleCStateFx)
        pv = ctypes.POINTER(VehicleCStateFx)
        cdll.vfx_step.argtypes = [pv, ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p]
        cdll.vfx_step.restype = None
        for name in ("vfx_reset", "vfx_telemetry", "vfx_safe_outputs"):
            getattr(cdll, name).argtypes, getattr(cdll, name).restype = [pv], None
        for name, nargs, real in (("veh_wrap_pif", 1, ctypes.c_float), ("fw_sinf", 1, ctypes.c_float),
                                  ("fw_cosf", 1, ctypes.c_float)):
            getattr(cdll, name).argtypes = [real] * nargs
            getattr(cdll, name).restype = real
        _LIB = cdll
    return _LIB
