"""Host test harness of the standalone C firmware (``firmware_py/c/fw.h``): one generated image built into a
shared object with the host gcc, driven through ctypes.

The shared object holds the firmware exactly as a board links it (``fw.c``, the build's shell and channel
sources: f32 ``vehicle.c``, ``fw_math.c``, ``channel_f32.c``; fx32 ``vehicle_fx32.c``, ``guidance_fx.c``,
``channel_fx32.c``, the generated ``fw_image.c``, compiled with the image's ``-DFW_BUILD_*``) plus a
four-line harness: the board's one ``static fw_state`` and its size. Nothing here runs on a board; it is how
the tests compare the standalone firmware with the Python-driven C shell
(:class:`firmware_py.targets.c_vehicle.NativeVehicleState`). Same cache and flags as :mod:`.c_build`.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import pathlib
import re
import shutil
import subprocess
import tempfile

import numpy as np

from ..fx_words import fx_from_double, fx_to_double
from ..vehicle.fx_formats import ACTUATOR_FRAC, SENSOR_FRAC
from . import c_layout
from .c_build import CFLAGS, SRC_DIR, NativeBuildError, _cache_dir

__all__ = ["FW_SOURCES", "BUILD_SOURCES", "BUILD_DEFINES", "FW_HEADERS", "image_build", "HARNESS", "layout_sha",
           "image_layout_sha",
           "build_host_library", "FwHost"]

#: the firmware's C sources (besides the generated fw_image.c), both builds
FW_SOURCES = ("fw.c", "vehicle.c", "fw_math.c", "channel_f32.c", "channel_fx32.c", "vehicle_fx32.c", "guidance_fx.c")
#: what a board of each build (fw_image.h's FW_BUILD_*) compiles, with ``BUILD_DEFINES[build]`` (the f32 build
#: has no double in it, the fx32 build no float or double at all)
BUILD_SOURCES = {"F32": ("fw.c", "vehicle.c", "fw_math.c", "channel_f32.c"),
                 "FX32": ("fw.c", "vehicle_fx32.c", "guidance_fx.c", "channel_fx32.c")}
BUILD_DEFINES = {"F32": "-DFW_BUILD_F32", "FX32": "-DFW_BUILD_FX32"}
FW_HEADERS = ("fw.h", "vehicle.h", "fw_math.h", "channel_f32.h", "channel_fx.h", "layout.h", "fw_fx.h",
              "guidance_fx.h")
#: the host harness: the board's static state, and sizes for the tests
HARNESS = """#include "fw.h"
static fw_state FWH_STATE;
fw_state *fwh_state(void) { return &FWH_STATE; }
uint32_t fwh_state_size(void) { return (uint32_t)sizeof(fw_state); }
"""


def layout_sha() -> str:
    """Short SHA-256 of the current tables' layout.h text (fw_image.h records it as FW_LAYOUT_SHA)."""
    return hashlib.sha256(c_layout.header_text().encode()).hexdigest()[:16]


def image_layout_sha(image_dir) -> str | None:
    """The FW_LAYOUT_SHA an image directory's fw_image.h was generated with (None if it has none): a build
    of an image whose value differs from :func:`layout_sha` is refused (stale image)."""
    m = re.search(r'^#define FW_LAYOUT_SHA "(\w+)"', (pathlib.Path(image_dir) / "fw_image.h").read_text(), re.M)
    return m[1] if m else None


def image_build(image_dir) -> str:
    """The build of an image directory (its fw_image.h's FW_BUILD_*): 'F32' or 'FX32'."""
    text = (pathlib.Path(image_dir) / "fw_image.h").read_text()
    m = re.search(r"^#define FW_IMAGE_BUILD_(F32|FX32) 1", text, re.M)
    if m is None:
        raise NativeBuildError(f"{image_dir}/fw_image.h names no build (FW_IMAGE_BUILD_F32 | FW_IMAGE_BUILD_FX32)")
    return m[1]


def build_host_library(image_dir) -> pathlib.Path:
    """Compile the firmware with the image in ``image_dir`` (fw_image.h, fw_image.c) into a cached .so.

    Raises
    ------
    NativeBuildError
        The image is stale (generated for another layout.h), no compiler, or the compilation failed.
    """
    image_dir = pathlib.Path(image_dir)
    if image_layout_sha(image_dir) != layout_sha():
        raise NativeBuildError(f"{image_dir}/fw_image.h was generated for another layout.h (the c_layout tables "
                               "changed): regenerate it with `hopfield-auv image ... --firmware DIR`")
    cc = os.environ.get("CC", "gcc")
    build = image_build(image_dir)
    sources = BUILD_SOURCES[build]
    h = hashlib.sha256()
    files = [SRC_DIR / n for n in sources + FW_HEADERS] + [image_dir / "fw_image.h", image_dir / "fw_image.c"]
    for p in files:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    h.update((HARNESS + " ".join(CFLAGS) + BUILD_DEFINES[build] + cc).encode())
    out_dir = _cache_dir() / "fw"
    path = out_dir / f"fw_{h.hexdigest()[:20]}.so"
    if path.exists():
        return path
    exe = shutil.which(cc)
    if exe is None:
        raise NativeBuildError(f"the firmware harness needs a C compiler: {cc!r} not found on PATH")
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        harness = pathlib.Path(tmp) / "fw_harness.c"
        harness.write_text(HARNESS)
        so = pathlib.Path(tmp) / "fw.so"
        cmd = [exe, *CFLAGS, BUILD_DEFINES[build], "-Wall", "-Werror", "-I", str(image_dir), "-I", str(SRC_DIR),
               "-o", str(so), str(harness), str(image_dir / "fw_image.c"), *[str(SRC_DIR / s) for s in sources],
               "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            raise NativeBuildError(f"{cc} failed ({r.returncode}) building the firmware: {r.stderr.strip()}")
        os.replace(so, path)
    return path


#: fw.h's FW_REAL of each build: (ctypes type, numpy dtype)
_REALS = {"F32": (ctypes.c_float, np.float32), "FX32": (ctypes.c_int32, np.int32)}


class FwHost:
    """The standalone firmware in-process: ``init`` / ``reset`` / ``step`` / ``command`` / ``telemetry`` on
    the library's one static ``fw_state`` (``real`` / ``dtype``: fw.h's FW_REAL of the image's build).

    The FX32 build's interface is in int32 words (fw.h): :meth:`step` and :meth:`telemetry` convert at this host
    boundary (``fx_from_double`` with the sensor formats, ``fx_to_double`` with the actuator formats and
    ``fw_telemetry_frac``); :meth:`step_q` and :meth:`telemetry_q` pass the words.

    Several FwHost of one image share the library and so its one state (``init`` starts it over)."""

    def __init__(self, image_dir):
        self.build = image_build(image_dir)
        real, self.dtype = _REALS[self.build]
        self.real = real
        self.lib = lib = ctypes.CDLL(str(build_host_library(image_dir)))
        self._s = np.zeros(14, self.dtype)
        self._a = np.zeros(5, self.dtype)
        lib.fwh_state.restype = ctypes.c_void_p
        lib.fwh_state_size.restype = ctypes.c_uint32
        lib.fw_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.fw_init.restype = ctypes.c_int
        lib.fw_reset.argtypes = [ctypes.c_void_p]
        lib.fw_reset.restype = None
        lib.fw_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p]
        lib.fw_step.restype = None
        lib.fw_command.argtypes = [ctypes.c_void_p, ctypes.c_int, real]
        lib.fw_command.restype = ctypes.c_int
        lib.fw_telemetry.argtypes = [ctypes.c_void_p]
        lib.fw_telemetry.restype = ctypes.POINTER(real)
        if self.build == "FX32":
            lib.fw_telemetry_frac.argtypes = [ctypes.c_void_p]
            lib.fw_telemetry_frac.restype = ctypes.POINTER(ctypes.c_int8)
        self.state = lib.fwh_state()
        self.image = ctypes.addressof(ctypes.c_uint8.in_dll(lib, "FW_IMAGE"))
        self.image_size = ctypes.c_uint32.from_address(self.image + 8).value     # fw_image.size
        self.state_size = lib.fwh_state_size()

    def init(self, image_address=None) -> int:
        """fw_init with the library's FW_IMAGE (or the image at ``image_address``); 0 or FW_E_*."""
        return self.lib.fw_init(self.state, self.image if image_address is None else image_address)

    def image_bytes(self) -> bytes:
        """The bytes of the const FW_IMAGE."""
        return ctypes.string_at(self.image, self.image_size)

    def reset(self) -> None:
        self.lib.fw_reset(self.state)

    def step(self, sensors, fresh: bool, actuators) -> None:
        """fw_step: 14 sensors in, 5 actuators out (numpy arrays; converted to and from FW_REAL: float32, or the
        FX32 build's words)."""
        if self.build == "FX32":
            self._s[...] = [fx_from_double(float(x), f) for x, f in zip(sensors, SENSOR_FRAC)]
            self.step_q(self._s, fresh, self._a)
            actuators[...] = [fx_to_double(int(q), f) for q, f in zip(self._a, ACTUATOR_FRAC)]
            return
        self._s[...] = sensors
        self.lib.fw_step(self.state, self._s.ctypes.data, 1 if fresh else 0, self._a.ctypes.data)
        actuators[...] = self._a

    def step_q(self, sensors_q, fresh: bool, actuators_q) -> None:
        """fw_step of the FX32 build on words: int32 arrays (SENSOR_FRAC in, ACTUATOR_FRAC out)."""
        s = np.ascontiguousarray(sensors_q, dtype=np.int32)
        self.lib.fw_step(self.state, s.ctypes.data, 1 if fresh else 0, self._a.ctypes.data)
        actuators_q[...] = self._a

    def command(self, code: int, value: float = 0.0) -> int:
        return self.lib.fw_command(self.state, code, 0 if self.build == "FX32" else value)

    def telemetry(self, n: int):
        """The first ``n`` telemetry values (a list; FX32: the words' values)."""
        if self.build == "FX32":
            return [fx_to_double(q, f) for q, f in zip(self.telemetry_q(n), self.telemetry_frac(n))]
        return self.lib.fw_telemetry(self.state)[:n]

    def telemetry_q(self, n: int):
        """The first ``n`` telemetry words of the FX32 build (a list of ints)."""
        return self.lib.fw_telemetry(self.state)[:n]

    def telemetry_frac(self, n: int):
        """The fraction bits of the first ``n`` telemetry words of the FX32 build (fw_telemetry_frac)."""
        return self.lib.fw_telemetry_frac(self.state)[:n]
