"""fw.c, fw_node.c and mcu/fw_replay.c compile alone: the repo's committed headers only (no generated image, no
recorded frames), for each build define, with the host gcc and arm-none-eabi-gcc; without a build define they
stop with the reason. Cross-built for the Cortex-M3 with -DFW_BUILD_FX32 their objects reference no float or
double helper; for the M4F with -DFW_BUILD_F32 no soft-double helper.
"""
import pathlib
import re
import shutil
import subprocess

import pytest

C_DIR = pathlib.Path(__file__).resolve().parents[1] / "firmware_py" / "c"
FILES = ("fw.c", "fw_node.c", "mcu/fw_replay.c")
ARM_LINE = "apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"
#: fw_node.c's run-time settings come from the build (hil_bridge/pil: node_defines), not from a header
NODE_DEFINES = ("-DFW_TICKS_PLANNED=3001", "-DFW_STATUS_EVERY=1", "-DFW_THETA_EVERY=10")
CPU = {"host": (), "m4f": ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"),
       "m3": ("-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft")}
#: libgcc's float and double helpers (run-time ABI and GCC names): __aeabi_d*, __aeabi_f*, __aeabi_[uil]*2d|2f,
#: __adddf3, __mulsf3, __floatsisf, ...
_FLOAT_HELPER = re.compile(r"__aeabi_(d\w+|f\w+|[uil]\w*2[df])|__\w+[sd]f\d?")


def _cc(cpu):
    cc = "gcc" if cpu == "host" else "arm-none-eabi-gcc"
    if shutil.which(cc) is None:
        pytest.skip("gcc not found" if cpu == "host" else ARM_LINE)
    return cc


def _compile(cpu, build, src, tmp_path, extra=()):
    obj = tmp_path / (pathlib.Path(src).stem + ".o")
    defs = [f"-DFW_BUILD_{build}"] if build else []
    r = subprocess.run([_cc(cpu), *CPU[cpu], "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", *extra, *defs,
                        *NODE_DEFINES, "-I", str(C_DIR), "-c", str(C_DIR / src), "-o", str(obj)],
                       capture_output=True, text=True, timeout=120)
    return r, obj


@pytest.mark.parametrize("cpu, build", [("host", "F32"), ("host", "FX32"), ("m4f", "F32"), ("m4f", "FX32"),
                                        ("m3", "FX32")])
@pytest.mark.parametrize("src", FILES)
def test_compiles_with_the_repos_headers_only(cpu, build, src, tmp_path):
    """-I firmware_py/c only: no fw_image.h, no fw_frames.c of a run is needed to compile."""
    r, obj = _compile(cpu, build, src, tmp_path, ("-Wdouble-promotion",) if build == "F32" else ())
    assert r.returncode == 0, r.stderr
    assert obj.stat().st_size > 0


@pytest.mark.parametrize("src", FILES)
def test_no_build_define_is_one_clear_error(src, tmp_path):
    r, _ = _compile("host", None, src, tmp_path)
    assert r.returncode != 0 and "compile with -DFW_BUILD_F32" in r.stderr and "-DFW_BUILD_FX32" in r.stderr


def _undefined(obj):
    nm = shutil.which("arm-none-eabi-nm")
    out = subprocess.run([nm, "-u", str(obj)], capture_output=True, text=True, check=True, timeout=60).stdout
    return [ln.split()[-1] for ln in out.splitlines() if ln.strip()]


@pytest.mark.parametrize("src", ["fw.c", "fw_node.c", "mcu/fw_replay.c"])
def test_fx32_objects_for_the_m3_call_no_float_helper(src, tmp_path):
    """arm-none-eabi-nm -u of the M3 -DFW_BUILD_FX32 object: no __aeabi_d*/__aeabi_f*/int<->float helper (the
    64-bit division __aeabi_ldivmod is fine), and the object does reference the firmware API (so nm read it)."""
    r, obj = _compile("m3", "FX32", src, tmp_path)
    assert r.returncode == 0, r.stderr
    und = _undefined(obj)
    assert any(n.startswith(("fw_", "vfx", "cfx_")) for n in und), und
    helpers = [n for n in und if _FLOAT_HELPER.fullmatch(n)]
    assert not helpers, helpers


@pytest.mark.parametrize("src", FILES)
def test_f32_objects_for_the_m4f_call_no_soft_double(src, tmp_path):
    r, obj = _compile("m4f", "F32", src, tmp_path, ("-Wdouble-promotion",))
    assert r.returncode == 0, r.stderr
    assert not [n for n in _undefined(obj) if re.fullmatch(r"__aeabi_(d\w+|\w+2d)|__\w*df\w*", n)]


def test_the_helper_pattern_sees_a_float_helper(tmp_path):
    """The check can fail: a double division on the M3 references __aeabi_ddiv, a float one __aeabi_fdiv."""
    src = tmp_path / "f.c"
    src.write_text("double d(double a, double b) { return a / b; }\nfloat f(float a, float b) { return a / b; }\n"
                   "float g(int a) { return (float)a; }\n")
    obj = tmp_path / "f.o"
    subprocess.run([_cc("m3"), *CPU["m3"], "-O2", "-c", str(src), "-o", str(obj)], check=True, timeout=60)
    helpers = {n for n in _undefined(obj) if _FLOAT_HELPER.fullmatch(n)}
    assert {"__aeabi_ddiv", "__aeabi_fdiv", "__aeabi_i2f"} <= helpers, helpers
