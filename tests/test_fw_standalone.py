"""fw.c, fw_node.c and mcu/fw_replay.c compile alone: the repo's committed headers only (no generated image, no
recorded frames), for each build define, with the host gcc and arm-none-eabi-gcc; without a build define they
take the core's build (FPU: f32, none: fx32), and every C file of firmware_py/c compiles for a Cortex-M with the
bare CPU flags (no define, no -I, no run settings). Cross-built for the Cortex-M3 with -DFW_BUILD_FX32 their objects reference no float or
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


ALL_C = sorted(str(p.relative_to(C_DIR)) for p in C_DIR.rglob("*.c"))


@pytest.mark.parametrize("cpu", ["m4f", "m3"])
@pytest.mark.parametrize("src", ALL_C)
def test_every_c_file_compiles_for_a_cortex_m_with_the_bare_cpu_flags(cpu, src, tmp_path):
    """A reviewer's check: ``arm-none-eabi-gcc <cpu flags> -c F`` from anywhere, nothing else."""
    obj = tmp_path / "x.o"
    r = subprocess.run([_cc(cpu), *CPU[cpu], "-std=c99", "-Wall", "-Wextra", "-Werror", "-c", str(C_DIR / src),
                        "-o", str(obj)], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("src", FILES)
def test_without_a_build_define_the_core_picks_the_build(src, tmp_path):
    """No -D: the M4F gets the f32 build (no soft-double helper), the M3 the fx32 build (no float helper)."""
    r, obj = _compile("m4f", None, src, tmp_path)
    assert r.returncode == 0, r.stderr
    assert not [s for s in _undefined(obj) if s.startswith("__aeabi_d")]
    r, obj = _compile("m3", None, src, tmp_path)
    assert r.returncode == 0, r.stderr
    assert not [s for s in _undefined(obj) if _FLOAT_HELPER.search(s)]


def test_node_defaults_are_the_main_jobs_run():
    """fw_node.c's defaults of the run settings are node_defines of the default waypoint mission."""
    from hil_bridge.pil.host import node_defines
    from hil_bridge.scenarios.config import MissionConfig
    text = (C_DIR / "fw_node.c").read_text()
    want = node_defines(MissionConfig(mission="waypoints"))
    for name in ("FW_TICKS_PLANNED", "FW_STATUS_EVERY", "FW_THETA_EVERY", "FW_PLANT_LOST_MS"):
        m = re.search(rf"#ifndef {name}\n#define {name} (\d+)", text)
        assert m and int(m[1]) == want[name], name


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
