"""The firmware's own sine and cosine (firmware_py/c/fw_math.c, firmware_py/fw_math.py) and the MCU builds of the
vehicle shell: C and Python bit for bit, accuracy against math.sin/cos with stated bounds, the f32 build single
precision only (host -Werror and the Cortex-M4F object's symbols), the fx32 build's objects integer only on a
Cortex-M3 (no float helper)."""
import math
import shutil
import subprocess

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from firmware_py import fw_math
from firmware_py.guidance.path_follower import wrap_pi_f32
from firmware_py.targets import c_build

INSTALL = "apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"
SRC = c_build.SRC_DIR
M4F = ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16")
M3 = ("-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft")
FLAGS = ("-O2", "-std=c99", "-ffp-contract=off")
F32_WARN = ("-Wdouble-promotion", "-Wfloat-conversion", "-Werror")

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
needs_arm = pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None or shutil.which("arm-none-eabi-nm") is None,
                               reason=INSTALL)

F32 = hs.floats(width=32, allow_nan=False, allow_infinity=False)
ANGLE = hs.floats(-1e4, 1e4, allow_nan=False)


@pytest.fixture(scope="module")
def ck():
    from firmware_py.targets.c_vehicle import math_helpers
    return math_helpers()


def _ulp32(v: float) -> float:
    v = abs(np.float32(v))
    return float(np.spacing(v)) if v != 0 else float(np.finfo(np.float32).smallest_subnormal)


# ---------------------------------------------------------------------------------------- C == Python
@needs_gcc
@settings(max_examples=2000, deadline=None)
@given(x=hs.one_of(F32, hs.floats(-1e4, 1e4, width=32), hs.sampled_from(
    [0.0, -0.0, 1e5, -1e5, 100000.0078125, 3.4028234663852886e38, 1e-45])))
def test_float_kernel_is_c_bit_for_bit(ck, x):
    s, c = fw_math.sincos_f32(x)
    assert (ck["sinf"](x), ck["cosf"](x)) == (s, c) and math.copysign(1, s) == math.copysign(1, ck["sinf"](x))
    assert fw_math.f32(s) == s and fw_math.f32(c) == c          # float32 values


@needs_gcc
@settings(max_examples=1000, deadline=None)
@given(x=hs.one_of(F32, hs.floats(-50, 50, width=32)))
def test_wrap_pi_f32_is_c_bit_for_bit(ck, x):
    w = wrap_pi_f32(x)
    assert ck["wrap_pif"](x) == w and fw_math.f32(w) == w
    if abs(x) < 1e4:
        assert -fw_math.f32(math.pi) <= w <= fw_math.f32(math.pi)


def test_non_finite_gives_nan_never_an_exception():
    for x in (math.inf, -math.inf, math.nan):
        assert all(math.isnan(v) for v in fw_math.sincos_f32(x))
        assert math.isnan(wrap_pi_f32(x))


# ------------------------------------------------------------------------------------------- accuracy
def test_float_kernel_within_stated_ulp_of_math():
    """Against math.sin/cos of the float32 argument rounded to float32: <= 1 ulp for |x| <= 4 (wrapped angles,
    measured 1.0), <= 2 ulp for |x| <= 1e4 where |result| >= 0.01 (measured 2.0), and <= 2^-23 absolute for
    |x| <= 1e4 (near the zeros the float32 pi/2 in three parts dominates: measured 7.6e-8)."""
    rng = np.random.default_rng(2)
    for lo, floor, bound in ((4.0, 0.0, 1.0), (1e4, 0.01, 2.0)):
        worst = 0.0
        for x in rng.uniform(-lo, lo, 20_000).tolist():
            x = fw_math.f32(x)
            for a, b in zip(fw_math.sincos_f32(x), (math.sin(x), math.cos(x))):
                if abs(b) >= floor:
                    worst = max(worst, abs(a - fw_math.f32(b)) / _ulp32(fw_math.f32(b)))
        assert worst <= bound, (lo, worst)
    worst_abs = 0.0
    for x in rng.uniform(-1e4, 1e4, 20_000).tolist() + [k * math.pi for k in range(-3000, 3001, 7)]:
        x = fw_math.f32(x)
        worst_abs = max(worst_abs, *(abs(a - b) for a, b in zip(fw_math.sincos_f32(x), (math.sin(x), math.cos(x)))))
    assert worst_abs <= 2.0 ** -23, worst_abs


# ------------------------------------------------------------------------------------------ the builds
def _compile(cc, args, src, out):
    r = subprocess.run([cc, *args, "-I", str(SRC), "-c", str(SRC / src), "-o", str(out)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return out


@needs_gcc
@pytest.mark.parametrize("src", ("vehicle.c", "fw_math.c"))
def test_f32_build_is_single_precision_on_the_host(tmp_path, src):
    """The f32 instance alone (FW_BUILD_F32) compiles with -Wdouble-promotion -Wfloat-conversion -Werror."""
    _compile("gcc", (*FLAGS, *F32_WARN, "-Wall", "-DFW_BUILD_F32"), src, tmp_path / "o.o")


@needs_arm
@pytest.mark.parametrize("src", ("vehicle.c", "fw_math.c"))
def test_m4f_f32_objects_call_no_soft_double(tmp_path, src):
    """Cortex-M4F (single-precision FPU) objects of the f32 build: no __aeabi_d* helper, no double libm call."""
    o = _compile("arm-none-eabi-gcc", (*M4F, *FLAGS, *F32_WARN, "-DFW_BUILD_F32"), src, tmp_path / "o.o")
    nm = subprocess.run(["arm-none-eabi-nm", str(o)], capture_output=True, text=True, timeout=60, check=True).stdout
    undefined = {line.split()[-1] for line in nm.splitlines() if " U " in line}
    assert not [s for s in undefined if s.startswith("__aeabi_d")], undefined
    assert not undefined & {"sin", "cos", "fmod", "floor", "sqrt", "atan2", "hypot", "sinf", "cosf"}, undefined
    if src == "vehicle.c":
        assert "vf32f_step" in nm and "vfx_step" not in nm


#: a soft-float or soft-double helper of the ARM EABI (the 64-bit integer division __aeabi_ldivmod is not one)
FLOAT_HELPER = r"__aeabi_(d\w*|f\w*|[uil]\w*2[df])"


@needs_arm
@pytest.mark.parametrize("src", ("vehicle_fx32.c", "channel_fx32.c", "guidance_fx.c", "vehicle.c", "fw_math.c"))
def test_m3_fx32_shell_compiles_with_the_own_math(tmp_path, src):
    """The fx32 build's objects (FW_BUILD_FX32, Cortex-M3, -mfloat-abi=soft; vehicle.c and fw_math.c compile to
    nothing there) compile with -Wall -Wextra -Werror and are integer only: no soft-float or soft-double helper, no
    libm call, and the shell's entry points are defined (so the check looked at the real code)."""
    import re
    o = _compile("arm-none-eabi-gcc", (*M3, *FLAGS, "-Wall", "-Wextra", "-Werror", "-DFW_BUILD_FX32"), src,
                 tmp_path / "o.o")
    nm = subprocess.run(["arm-none-eabi-nm", str(o)], capture_output=True, text=True, timeout=60, check=True).stdout
    undefined = {line.split()[-1] for line in nm.splitlines() if " U " in line}
    assert not [u for u in undefined if re.fullmatch(FLOAT_HELPER, u)], undefined
    assert not undefined & {"sin", "cos", "sinf", "cosf", "fmod", "floor", "sqrt", "hypot"}, undefined
    defined = {line.split()[-1] for line in nm.splitlines() if " T " in line}
    want = {"vehicle_fx32.c": {"vfx_step", "vfx_reset", "vfx_telemetry"}, "channel_fx32.c": {"cfx_step_q"},
            "guidance_fx.c": {"gfx_sincos", "gfx_reference_at"}, "vehicle.c": set(), "fw_math.c": set()}[src]
    assert want <= defined and (defined or src in ("vehicle.c", "fw_math.c")), defined
    if src in ("vehicle.c", "fw_math.c"):
        assert not defined, defined


# ------------------------------------------------------------------ on the emulated microcontrollers
_START = r"""
#include <stdint.h>
#include <stdlib.h>
extern int main(void);
extern uint32_t _estack, _sidata, _sdata, _edata, _sbss, _ebss;
extern void initialise_monitor_handles(void);
void Reset_Handler(void) {
#ifdef __ARM_FP
    *(volatile uint32_t *)0xE000ED88 |= (0xFu << 20);      /* CPACR: the FPU on before any float instruction */
    __asm volatile("dsb; isb");
#endif
    uint32_t *s = &_sidata, *d = &_sdata;
    while (d < &_edata) *d++ = *s++;
    for (d = &_sbss; d < &_ebss;) *d++ = 0;
    initialise_monitor_handles();
    exit(main());
}
void Default_Handler(void) { for (;;) {} }
void _init(void) {}
void _fini(void) {}
__attribute__((section(".isr_vector"))) const void *vectors[8] = {
    &_estack, Reset_Handler, Default_Handler, Default_Handler, Default_Handler, Default_Handler, Default_Handler,
    Default_Handler};
#include "channel_f32.h"
#include "channel_fx.h"
/* the channels are not under test here: stubs, so vehicle.c (wrap_pi, hypot) links alone */
float cf32_step(cf32_state *st, float y, float v, int adapt) { (void)st; (void)v; (void)adapt; return y; }
"""
_LINK = """MEMORY { FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 4M  RAM (rwx) : ORIGIN = 0x20000000, LENGTH = 4M }
_estack = ORIGIN(RAM) + LENGTH(RAM);
SECTIONS {
  .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
  .text : { *(.text*) *(.rodata*) } > FLASH
  .ARM.exidx : { *(.ARM.exidx*) } > FLASH
  _sidata = LOADADDR(.data);
  .data : { _sdata = .; *(.data*) _edata = .; } > RAM AT > FLASH
  .bss : { _sbss = .; *(.bss*) *(COMMON) _ebss = .; } > RAM
  end = .; _end = .;
}
"""
_MAIN = r"""
#include <stdio.h>
#include <stdint.h>
#include <string.h>
#include "fw_math.h"
#include "vehicle.h"
static unsigned long long bits(REAL f) { unsigned long long u = 0; memcpy(&u, &f, sizeof f); return u; }
int main(void) {
    uint32_t x = 12345;
    for (int i = 0; i < 1000; i++) {             /* half over +-1e4 (headings), half over +-4 (wrapped angles) */
        x = x * 1103515245u + 12345u;
        REAL a = ((REAL)(x >> 8) / (REAL)16777216 - (REAL)0.5) * (i < 500 ? (REAL)20000 : (REAL)8), s, c;
        SINCOS(a, &s, &c);
        printf("%llx %llx %llx %llx %llx\n", bits(a), bits(s), bits(c), bits(WRAP(a)), bits(HYPOT(a, s)));
    }
    return 0;
}
"""
QEMU_BUILDS = {   # board: (cpu flags, build macro, the REAL type and its kernels); the fx32 build's integer
    # guidance on the M3 is tests/test_guidance_fx.py's
    "mps2-an386": (M4F, "-DFW_BUILD_F32", "-DREAL=float -DSINCOS=fw_sincosf -DWRAP=veh_wrap_pif -DHYPOT=hypot32"),
}


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None,
                    reason=INSTALL)
@pytest.mark.parametrize("board", sorted(QEMU_BUILDS))
def test_kernels_on_the_emulated_mcu_are_python_bit_for_bit(tmp_path, board):
    """The kernels cross-built with newlib and run on the QEMU board (M4F: fw_sincosf, wrap_pi in float, the f32
    range's sqrtf) give the Python mirror's bits."""
    import struct

    from firmware_py.guidance.path_follower import hypot_f32
    cpu, build, real = QEMU_BUILDS[board]
    (tmp_path / "start.c").write_text(_START)
    (tmp_path / "link.ld").write_text(_LINK)
    # hypot32: the f32 build's range (vehicle.c's static hypotf_plain), written out for the test
    (tmp_path / "main.c").write_text("#include <math.h>\nstatic float hypot32(float x, float y) "
                                     "{ return sqrtf(x * x + y * y); }\n" + _MAIN)
    elf = tmp_path / "fw.elf"
    cmd = ["arm-none-eabi-gcc", *cpu, *FLAGS, build, *real.split(), "-I", str(SRC), "--specs=rdimon.specs",
           "-nostartfiles", "-T", str(tmp_path / "link.ld"), str(tmp_path / "start.c"), str(tmp_path / "main.c"),
           str(SRC / "vehicle.c"), str(SRC / "fw_math.c"), "-lm", "-o", str(elf)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    r = subprocess.run(["qemu-system-arm", "-M", board, "-nographic", "-semihosting-config", "enable=on,target=native",
                        "-kernel", str(elf)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.split()
    assert len(lines) == 5000
    f32 = board == "mps2-an386"
    fmt = "<f" if f32 else "<d"
    val = (lambda h: struct.unpack(fmt, struct.pack("<I" if f32 else "<Q", int(h, 16)))[0])
    for k in range(0, 5000, 5):
        a, s, c, w, h = (val(v) for v in lines[k:k + 5])
        want = (*fw_math.sincos_f32(a), wrap_pi_f32(a), hypot_f32(a, s))
        assert (s, c, w, h) == want, (k // 5, a)
