"""The standalone C firmware (firmware_py/c/fw.h) from its generated image against the Python-driven C shell.

Independent paths: ``vehicle.init(image)`` gives a :class:`NativeVehicleState` whose arrays and structs Python
allocated and filled, whose commands and reset are Python (firmware.py, control.py); the standalone firmware
is fw.c + the generated fw_image.c + the same C step code in one shared object, with no Python in it but the
ctypes calls of the harness: fw_init copies the image, fw_reset / fw_command are C. Both fly the same
waypoint mission (commands at tick 1 as the mission runner gives them); every tick's actuators and telemetry
must be equal bit for bit. Then: the image is byte-identical across generations, fw_init refuses a corrupted
image with the right FW_E_*, the C compiles for the host with no Python headers and for Cortex-M (the f32 build
with no soft-double helper), and the cross-built firmware replays the mission in QEMU bit for bit within the
budgets (f32 on the M4F, fx32 on the M3 and the M4F).
"""
import ctypes
import math
import re
import shutil
import subprocess
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as hs

from firmware_py import vehicle
from firmware_py.design import fw_image
from firmware_py.targets import c_build
from firmware_py.targets.fw_host import BUILD_DEFINES, BUILD_SOURCES, FW_SOURCES, FwHost
from firmware_py.fx_words import fx_from_double, fx_to_double
from firmware_py.vehicle import Mode
from firmware_py.vehicle.fx_formats import ACTUATOR_FRAC, SENSOR_FRAC
from hil_bridge.runner import InProcessLink, make_plant, run_lockstep
from hil_bridge.scenarios.missions import MISSION_COMMANDS, mission_setup

pytestmark = pytest.mark.skipif(c_build.shutil.which("gcc") is None, reason="the standalone firmware needs gcc")

TARGETS = ("c-f32", "c-fx32")
BUILD = {"c-f32": "F32", "c-fx32": "FX32"}
TICKS = 601                                   # 60 s at 0.1 s after the boot tick
N_TEL = len(vehicle.TELEMETRY_FIELDS)
ARM_LINE = "apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"
CMD = {c: i for i, c in enumerate(fw_image.FW_COMMANDS)}
REFUSAL = {r: i + 1 for i, r in enumerate(fw_image.FW_REFUSALS)}
ERR = {e: i + 1 for i, e in enumerate(fw_image.FW_ERRORS)}
#: firmware.command's refusal texts -> FW_R_* (the reason's beginning)
REASONS = (("arm refused in", "not_standby"), ("arm refused: active faults", "faults_active"),
           ("MISSION refused in", "not_standby"), ("MISSION refused: not armed", "not_armed"),
           ("MISSION refused: active faults", "faults_active"), ("cannot command STANDBY", "bad_mode"))


def _fw_command(name, value):
    """firmware.command (name, value) -> the fw_command code."""
    if name == "mode":
        return CMD[str(value).lower()]
    return CMD[name]


@pytest.fixture(scope="module")
def setups(tmp_path_factory):
    """(image dir, fresh NativeVehicleState) per target: the image written before the state runs a tick."""
    out = {}
    for tg in TARGETS:
        _, _, fw = mission_setup("waypoints", 0.1, target=tg)
        d = tmp_path_factory.mktemp(tg)
        fw_image.write_firmware_image(fw, d)
        out[tg] = (d, fw)
        _IMAGES[tg] = fw_image.firmware_image(fw)
    return out


_IMAGES = {}


@pytest.fixture(scope="module")
def images(setups):
    """The FirmwareImage (ctypes description and bytes) of each setup, taken before any step."""
    return _IMAGES


def _run_standalone(host, ticks, commands):
    plant, sm = make_plant(2.0)
    link = InProcessLink()
    by_tick = {}
    for k, name, value in commands:
        by_tick.setdefault(k, []).append(_fw_command(name, value))
    sens, act = np.zeros(14), np.zeros(5)
    rec_a, rec_t, results = np.zeros((ticks, 5)), np.zeros((ticks, N_TEL)), []
    for k in range(ticks):
        sm.measure(plant.x, ts_s=0.1, out=sens)
        link.send_sensors(k, sens)
        fresh, s_in = link.recv_sensors(k)
        for code in by_tick.get(k, ()):
            results.append(host.command(code))
        host.step(np.ascontiguousarray(s_in, dtype=np.float64), bool(fresh), act)
        rec_a[k] = act
        rec_t[k] = host.telemetry(N_TEL)
        link.send_actuators(k, act)
        plant.command(link.recv_actuators(k))
        plant.step(0.1)
    return rec_a, rec_t, results


@pytest.mark.parametrize("target", ["c-f32", "c-fx32"])
def test_mission_bit_identical_to_native_shell(setups, target):
    """60 s waypoint mission: fw_init/fw_command/fw_step == NativeVehicleState, actuators and telemetry every tick."""
    d, fw = setups[target]
    host = FwHost(d)
    assert host.init() == 0
    assert host.telemetry(N_TEL) == fw.telemetry.tolist()        # fw_init ends with fw_reset == vehicle.init's
    plant, sens = make_plant(2.0)
    ref = run_lockstep(plant, sens, fw, ticks=TICKS, commands=list(MISSION_COMMANDS))
    rec_a, rec_t, results = _run_standalone(host, TICKS, MISSION_COMMANDS)
    assert results == [0, 0] and all(ok for *_, ok, _ in ref.info["commands"])
    assert np.array_equal(rec_a, ref.actuators)
    assert np.array_equal(rec_t, ref.telemetry)
    mode = rec_t[:, vehicle.TELEMETRY_FIELDS.index("mode")]
    assert np.count_nonzero(mode == Mode.MISSION) == TICKS - 1      # the mission really flew


@pytest.mark.parametrize("target", ["c-f32", "c-fx32"])
def test_commands_and_reset_mirror_firmware_py(target):
    """Every command in every mode: fw_command accepts what firmware.command accepts, refuses with the code of its
    reason, and every step's actuators and telemetry stay identical (failsafe, reset, re-arm, link conflict)."""
    _, _, fw = mission_setup("waypoints", 0.1, target=target)
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        fw_image.write_firmware_image(fw, d)
        host = FwHost(d)
        assert host.init() == 0
        script = {0: ["arm", "mission", "standby", "disarm"], 2: ["mission", "arm", "arm", "mission", "mission"],
                  5: ["standby", "standby", "mission", "disarm", "mission", "arm", "mission"],
                  9: ["failsafe_test", "arm", "mission", "standby", "failsafe_test", "disarm"],
                  14: ["reset", "standby", "arm"], 17: ["arm", "mission"], 25: ["link_conflict", "arm", "mission"],
                  28: ["reset"], 30: ["arm", "mission"]}
        plant, sm = make_plant(2.0)
        sens, act_c, act_p = np.zeros(14), np.zeros(5), np.zeros(5)
        seen = set()
        for k in range(40):
            sm.measure(plant.x, ts_s=0.1, out=sens)
            for name in script.get(k, ()):
                pname, value = ("mode", name.upper()) if name in ("mission", "standby") else (name, None)
                ok, why = vehicle.command(fw, pname, value)
                code = host.command(CMD[name])
                want = 0 if ok else REFUSAL[next(r for pre, r in REASONS if why.startswith(pre))]
                assert code == want, (k, name, why, code)
                seen.add((name, code))
            vehicle.step(fw, sens, True, act_p)
            host.step(sens, True, act_c)
            assert np.array_equal(act_c, act_p), k
            assert host.telemetry(N_TEL) == fw.telemetry.tolist(), k
            plant.command(act_p)
            plant.step(0.1)
        refused = {c for _, c in seen if c}
        # (faults_active: an active fault means FAILSAFE, so arm / MISSION refuse with not_standby first; the
        # check stays in both as a guard)
        assert refused == {REFUSAL[r] for r in ("not_standby", "not_armed", "bad_mode")}
        assert host.command(99) == REFUSAL["unknown"]


@pytest.mark.parametrize("target", TARGETS)
def test_image_deterministic_across_generations(setups, target, tmp_path):
    """Two independent setups of the same mission and target: the same fw_image.h / fw_image.c bytes."""
    d0, _ = setups[target]
    _, _, fw1 = mission_setup("waypoints", 0.1, target=target)
    fw_image.write_firmware_image(fw1, tmp_path)
    for name in ("fw_image.h", "fw_image.c"):
        assert (tmp_path / name).read_bytes() == (d0 / name).read_bytes(), name
    with pytest.raises(ValueError, match="freshly initialized"):
        vehicle.step(fw1, np.zeros(14), False, np.zeros(5))
        fw_image.firmware_image(fw1)


def test_floats_are_exact(setups):
    """Every float in the image is a hex literal (float32 ones with 'f'), and a decimal float never appears."""
    d, _ = setups["c-f32"]
    src = (d / "fw_image.c").read_text()
    assert re.search(r"-?0x[0-9a-f.]+p[+-]\d+f", src)
    assert not re.search(r"(?<![\w.])\d+\.\d+(?:e[+-]?\d+)?(?![\w.])", src.split("const fw_image FW_IMAGE", 1)[1])


@pytest.mark.parametrize("target", TARGETS)
def test_init_refuses_a_corrupted_image(setups, target):
    """magic, version, size, ABI, build, one data byte: each corruption its FW_E_*; a refused state is inert."""
    d, _ = setups[target]
    host = FwHost(d)
    good = host.image_bytes()
    assert fw_image.FW_MAGIC == int.from_bytes(good[:4], "little")
    buf = ctypes.create_string_buffer(len(good) + 8)
    base = (ctypes.addressof(buf) + 7) & ~7                       # 8-aligned, as the const image is

    def init_with(data):
        ctypes.memmove(base, data, len(data))
        return host.init(base)

    assert init_with(good) == 0
    for word, err in ((0, "magic"), (1, "version"), (2, "size"), (4, "abi"), (5, "build")):
        bad = bytearray(good)
        bad[4 * word] ^= 0x04
        assert init_with(bytes(bad)) == ERR[err], err
    for pos in (24, 24 + 8 * 7 + 3, len(good) // 2, len(good) - 1):      # scalars, arrays, the parameter table
        bad = bytearray(good)
        bad[pos] ^= 0x10
        assert init_with(bytes(bad)) == ERR["crc"], pos
    assert host.lib.fw_init(None, host.image) == ERR["null"]
    act = np.full(5, 7.0)
    host.step(np.zeros(14), True, act)
    assert np.all(act == 0.0)                                     # not ready: zeros, no step
    assert host.command(CMD["arm"]) == REFUSAL["not_ready"]
    assert host.init() == 0 and host.command(CMD["reset"]) == 0


def _compile(cc, flags, image_dir, sources, tmp_path):
    objs = []
    for s in sources:
        o = tmp_path / (s.name + ".o")
        r = subprocess.run([cc, *flags, "-I", str(image_dir), "-I", str(c_build.SRC_DIR), "-c", str(s), "-o", str(o)],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, (s.name, r.stderr)
        objs.append(o)
    return objs


def _sources(image_dir, names=FW_SOURCES):
    return [c_build.SRC_DIR / n for n in names] + [image_dir / "fw_image.c"]


@pytest.mark.parametrize("target", TARGETS)
def test_standalone_compiles_without_python(setups, target, tmp_path):
    """gcc -std=c99 -Wall -Werror -c of every firmware source: no Python header reached (none on the path)."""
    d, _ = setups[target]
    define = BUILD_DEFINES[BUILD[target]]
    srcs = _sources(d, BUILD_SOURCES[BUILD[target]])
    for s in srcs + [c_build.SRC_DIR / "fw.h", d / "fw_image.h"]:
        assert "Python.h" not in s.read_text()
    _compile("gcc", ["-std=c99", "-Wall", "-Werror", "-ffp-contract=off", "-O2", define], d, srcs, tmp_path)
    # the API and the generated image also under the stricter warnings a board's build may use
    strict = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Wcast-qual", "-Wshadow", "-Werror", "-O2", define]
    _compile("gcc", strict, d, [c_build.SRC_DIR / "fw.c", d / "fw_image.c"], tmp_path)
    # the image refuses the other build's define
    other = BUILD_DEFINES["FX32" if target == "c-f32" else "F32"]
    r = subprocess.run(["gcc", "-std=c99", other, "-I", str(d), "-I", str(c_build.SRC_DIR), "-c", str(d / "fw_image.c"),
                        "-o", str(tmp_path / "x.o")], capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "build: compile it with " + define in r.stderr


def _need_arm():
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip(ARM_LINE)


M4F = ["-std=c99", "-Wall", "-Werror", "-O2", "-ffp-contract=off", "-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard",
       "-mfpu=fpv4-sp-d16"]
M3 = ["-std=c99", "-Wall", "-Werror", "-O2", "-ffp-contract=off", "-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft"]


def test_cross_compiles_f32_cortex_m4f(setups, tmp_path):
    """The f32 firmware (fw.c, the image, vehicle.c, fw_math.c, channel_f32.c) compiles for the Cortex-M4F."""
    _need_arm()
    d, _ = setups["c-f32"]
    _compile("arm-none-eabi-gcc", M4F + [BUILD_DEFINES["F32"]], d, _sources(d, BUILD_SOURCES["F32"]), tmp_path)


def test_cross_compiles_fx32_image_and_api_cortex_m3(setups, tmp_path):
    """fw.c and the fx32 image compile for the Cortex-M3 (no FPU) today."""
    _need_arm()
    d, _ = setups["c-fx32"]
    _compile("arm-none-eabi-gcc", M3 + [BUILD_DEFINES["FX32"]], d, _sources(d, ("fw.c",)), tmp_path)


def test_cross_compiles_fx32_cortex_m3(setups, tmp_path):
    """The whole fx32 firmware (fw.c, vehicle_fx32.c, guidance_fx.c, channel_fx32.c, the image) compiles for the
    Cortex-M3 and is integer only: the fx32 entry points are defined, and no object references a soft-float or
    soft-double helper (``__aeabi_d*``, ``__aeabi_f*``, int <-> float conversions; the 64-bit integer division
    ``__aeabi_ldivmod`` is allowed)."""
    _need_arm()
    d, _ = setups["c-fx32"]
    objs = _compile("arm-none-eabi-gcc", M3 + [BUILD_DEFINES["FX32"]], d, _sources(d, BUILD_SOURCES["FX32"]),
                    tmp_path)
    nm = subprocess.run(["arm-none-eabi-nm", *map(str, objs)], capture_output=True, text=True, timeout=60).stdout
    assert "vf32f_step" not in nm and "cf32_step" not in nm                            # the fx32 build only
    assert {"T fw_step", "T vfx_step", "T cfx_step_q", "T gfx_sincos"} <= {" ".join(ln.split()[-2:]) for ln in
                                                                          nm.splitlines()}
    undef = {ln.split()[-1] for ln in nm.splitlines() if ln.split()[:1] == ["U"]}
    floats = {u for u in undef if re.fullmatch(r"__aeabi_(d\w*|f\w*|[uil]\w*2[df])", u)}
    assert not floats, floats


def test_fw_f32_object_calls_no_soft_double(setups, tmp_path):
    """arm-none-eabi-nm of the M4F objects of the whole f32 firmware (fw.c, vehicle.c, channel_f32.c, fw_math.c,
    the image), built with -DFW_BUILD_F32 -Wdouble-promotion -Werror: no soft-double helper referenced, and
    the f32 step is there (so the check looked at the real code)."""
    _need_arm()
    from hil_bridge.pil.build import soft_double_helpers, symbols
    d, _ = setups["c-f32"]
    objs = _compile("arm-none-eabi-gcc", M4F + [BUILD_DEFINES["F32"], "-Wdouble-promotion"], d,
                    _sources(d, BUILD_SOURCES["F32"]), tmp_path)
    assert {"fw_step", "vf32f_step", "cf32_step", "fw_sincosf"} <= {n for o in objs for t, n in symbols(o) if t == "T"}
    helpers = {o.name: soft_double_helpers(o) for o in objs}
    assert not any(helpers.values()), helpers
    nm = subprocess.run(["arm-none-eabi-nm", *map(str, objs)], capture_output=True, text=True, timeout=60).stdout
    assert "__aeabi_d" not in nm, nm


@pytest.mark.parametrize("target", TARGETS)
def test_mcu_ram_within_goal(setups, target, tmp_path):
    """sizeof(fw_state) plus the image's RAM storage FW_RAM (fw_image.c) on the Cortex-M (nm -S of
    `fw_state FWS;` and of the image object): the whole firmware's RAM but the stack, within the 16 KiB goal;
    the host's sizeof agrees with the harness's."""
    _need_arm()
    d, _ = setups[target]
    define = BUILD_DEFINES[BUILD[target]]
    flags = (M4F if target == "c-f32" else M3) + [define]
    probe = tmp_path / "probe.c"
    probe.write_text('#include "fw.h"\nfw_state FWS;\n')
    sizes = {}
    for cc, fl in (("gcc", ["-std=c99", "-O2", define]), ("arm-none-eabi-gcc", flags)):
        objs = _compile(cc, fl, d, [probe, d / "fw_image.c"], tmp_path)
        nm = subprocess.run([cc.replace("gcc", "nm"), "-S", *map(str, objs)], capture_output=True, text=True,
                            timeout=60)
        syms = {p[-1]: int(p[1], 16) for p in (ln.split() for ln in nm.stdout.splitlines()) if len(p) == 4}
        sizes[cc] = (syms["FWS"], syms["FW_RAM"])
    assert sizes["gcc"][0] == FwHost(d).state_size
    assert 0 < sum(sizes["arm-none-eabi-gcc"]) <= 16 * 1024, sizes


# --------------------------------------------------------------------------------- random commands and frames
_BASE = np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 20.0, 20.0, 20.0, 0.0, 0.0, 0.0, 0.0, 0.0])
_EVENT = hs.one_of(hs.sampled_from(fw_image.FW_COMMANDS),
                   hs.tuples(hs.sampled_from(("good", "stale", "bad", "jump")), hs.integers(0, 13),
                             hs.sampled_from((math.nan, math.inf, -math.inf, 1e6, -1e6))))


@pytest.fixture(scope="module")
def fresh_pair(tmp_path_factory):
    """A fresh c-f32 NativeVehicleState and the standalone firmware of its image (never stepped before)."""
    _, _, fw = mission_setup("waypoints", 0.1, target="c-f32")
    d = tmp_path_factory.mktemp("pair")
    fw_image.write_firmware_image(fw, d)
    host = FwHost(d)
    assert host.init() == 0
    return fw, host


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(events=hs.lists(_EVENT, min_size=20, max_size=80))
def test_random_commands_and_frames(fresh_pair, events):
    """Any sequence of commands and frames (usable, stale, non-finite or out of range, jumps): fw_command's
    accept/refuse equals firmware.command's and every step's actuators and telemetry are identical."""
    fw, host = fresh_pair
    act_c, act_p = np.zeros(5), np.zeros(5)
    t = 0.0
    good = ("good", 0, 0.0)
    # every example starts flying a mission (from wherever the last one left the state), then anything
    for ev in [good, "reset", good, good, "arm", "mission", good, good] + events:
        if isinstance(ev, str):
            pname, value = ("mode", ev.upper()) if ev in ("mission", "standby") else (ev, None)
            ok, _ = vehicle.command(fw, pname, value)
            assert (host.command(CMD[ev]) == 0) == ok, ev
            continue
        kind, i, v = ev
        t += 0.1
        frame = _BASE.copy()
        frame[6] += 2.0 * t                                 # moving on at 2 ft/s: consecutive frames plausible
        if kind == "bad":
            frame[i] = v
        elif kind == "jump":
            frame[i] += 3.0
        fresh = kind != "stale"
        vehicle.step(fw, frame, fresh, act_p)
        host.step(frame, fresh, act_c)
        assert np.array_equal(act_c, act_p)
        assert host.telemetry(N_TEL) == fw.telemetry.tolist() or \
            np.array_equal(np.array(host.telemetry(N_TEL)), fw.telemetry, equal_nan=True)


# ---------------------------------------------------------------------------------------------- the command line
@pytest.mark.parametrize("argv, flag", [
    (["image", "waypoints", "--firmware", "{d}", "--target", "f64"], "--target"),
    (["image", "linear", "--firmware", "{d}", "--target", "c-f32"], "--firmware"),
    (["image", "waypoints", "--firmware", "{d}"], "--target"),
    (["image", "waypoints", "--target", "c-f32", "--json", "{d}/x.json"], "--target"),
    (["image", "waypoints", "--firmware", "{d}", "--target", "c-f99"], "--target")])
def test_cli_bad_input_one_line_exit_2(argv, flag, tmp_path, capsys):
    from hil_bridge.cli import main
    rc = main([a.format(d=tmp_path) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("hopfield-auv: error: " + flag), err
    assert not (tmp_path / "fw_image.c").exists()


def test_cli_writes_the_image(setups, tmp_path, capsys):
    """`hopfield-auv image waypoints --firmware DIR --target c-f32` writes the generator's bytes."""
    from hil_bridge.cli import main
    assert main(["image", "waypoints", "--firmware", str(tmp_path), "--target", "c-f32"]) == 0
    d, _ = setups["c-f32"]
    for name in ("fw_image.h", "fw_image.c"):
        assert (tmp_path / name).read_bytes() == (d / name).read_bytes()
    assert capsys.readouterr().out.count("wrote ") == 2


_MAIN = r"""#include <math.h>
#include <stdio.h>
#include "fw.h"
#ifdef FW_BUILD_FX32
static const int8_t SF[VEH_N_SENS] = FW_SENSOR_FRAC;     /* the sensor words, nearest (fx_from_double) */
#define SV(x, i) ((FW_REAL)floor((x) * (double)((int64_t)1 << SF[i]) + 0.5))
#else
#define SV(x, i) ((FW_REAL)(x))
#endif
static fw_state st;                      /* the board's one static state */
int main(void)
{
    FW_REAL s[VEH_N_SENS] = {0}, a[VEH_N_ACT];
    int rc = fw_init(&st, &FW_IMAGE);
    printf("%d\n", rc);
    for (int k = 0; k < 40; k++) {
        s[VEH_S_U_FPS] = SV(2, VEH_S_U_FPS); s[VEH_S_X_FT] = SV(20 + 0.2 * k, VEH_S_X_FT);
        s[VEH_S_Y_FT] = SV(20, VEH_S_Y_FT); s[VEH_S_Z_FT] = SV(20, VEH_S_Z_FT);
        if (k == 1) {
            int arm = fw_command(&st, FW_CMD_ARM, 0);
            printf("%d %d\n", arm, fw_command(&st, FW_CMD_MISSION, 0));
        }
        fw_step(&st, s, k != 7, a);
        for (int i = 0; i < VEH_N_ACT; i++)
            printf("%a\n", (double)a[i]);
    }
    return 0;
}
"""


@pytest.mark.parametrize("target", TARGETS)
def test_standalone_executable_matches_the_harness(setups, target, tmp_path):
    """A plain C program (one static fw_state, the build's sources only, --gc-sections): the same actuators as
    the harness library given the same frames and commands."""
    d, _ = setups[target]
    main = tmp_path / "main.c"
    main.write_text(_MAIN)
    exe = tmp_path / "fw"
    build = "F32" if target == "c-f32" else "FX32"
    cmd = ["gcc", "-std=c99", "-Wall", "-Werror", "-O2", "-ffp-contract=off", "-ffunction-sections", BUILD_DEFINES[build],
           "-Wl,--gc-sections", "-I", str(d), "-I", str(c_build.SRC_DIR), "-o", str(exe), str(main),
           *map(str, _sources(d, BUILD_SOURCES[build])), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=30).stdout.split("\n")
    host = FwHost(d)
    assert out[0] == "0" and host.init() == 0
    got = [float.fromhex(x) for x in out[1:] if x and " " not in x]
    assert out[6] == "0 0"                                    # arm, MISSION accepted at tick 1
    want, s, a = [], np.zeros(14), np.zeros(5)
    aq = np.zeros(5, np.int32)
    for k in range(40):
        s[0], s[6], s[7], s[8] = 2.0, 20 + 0.2 * k, 20.0, 20.0
        if k == 1:
            assert (host.command(CMD["arm"]), host.command(CMD["mission"])) == (0, 0)
        if build == "FX32":                                    # the words, as the program's SV
            host.step_q([fx_from_double(x, f) for x, f in zip(s, SENSOR_FRAC)], k != 7, aq)
            want += [float(q) for q in aq]
        else:
            host.step(s, k != 7, a)
            want += a.tolist()
    assert len(got) == 200 and got == want
    assert len(set(got[5 * 2 + 4::5])) > 1                     # the shaft command moves: the mission flies


@pytest.mark.parametrize("target, flash_segments", [("c-f32", True), ("c-f32", False), ("c-fx32", True)])
def test_state_after_init_is_the_python_state(target, flash_segments, tmp_path):
    """fw_init's state read back through the ctypes mirrors: every scalar member of the vehicle and channel
    structs equals the Python init's, and every pointer reaches an array with the Python array's contents."""
    from firmware_py.targets.c_layout import VehicleCStateF32, VehicleCStateFx
    _, _, fw = mission_setup("waypoints", 0.1, target=target)
    fw_image.write_firmware_image(fw, tmp_path, flash_segments=flash_segments)
    host = FwHost(tmp_path)
    assert host.init() == 0
    veh_type = VehicleCStateF32 if target == "c-f32" else VehicleCStateFx
    assert type(fw._c) is veh_type
    veh = veh_type.from_address(host.state)            # fw_state starts with its veh_state_f32 | veh_state_fx
    chans = [fw.crs, fw.dep, fw.spd]
    ch_type = type(chans[0])
    off = -(-ctypes.sizeof(veh_type) // ctypes.alignment(ch_type)) * ctypes.alignment(ch_type)
    c_chans = [ch_type.from_address(host.state + off + k * ctypes.sizeof(ch_type)) for k in range(3)]
    arrays = {"seg": fw.seg, "sens": fw.sens, "ref": fw.ref, "err": fw.err, "cmd": fw.cmd, "out": fw.out,
              "telemetry": fw.telemetry, "sns_lim": fw.sns_lim} if target == "c-f32" else {"seg_q": fw.seg_q}
    n_seg = fw.n_seg if flash_segments else (fw.seg if target == "c-f32" else fw.seg_q).shape[0]
    for (name, _), want in ((f, getattr(fw._c, f[0])) for f in veh_type._fields_):
        got = getattr(veh, name)
        if name.startswith("p_"):
            key = name[2:]
            if key in arrays:
                a = arrays[key][:n_seg] if key in ("seg", "seg_q") else arrays[key]
                view = np.ctypeslib.as_array(ctypes.cast(got, ctypes.POINTER(np.ctypeslib.as_ctypes_type(a.dtype))),
                                             (a.size,))
                assert np.array_equal(view, a.ravel()), key
            continue
        assert (got[:] if isinstance(got, ctypes.Array) else got) == \
            (want[:] if isinstance(want, ctypes.Array) else want), name
    for cc, pc in zip(c_chans, chans):
        for name, _ in ch_type._fields_:
            got, want = getattr(cc, name), getattr(pc, name)
            if not name.startswith("p_"):
                assert (got[:] if isinstance(got, ctypes.Array) else got) == \
                    (want[:] if isinstance(want, ctypes.Array) else want), name
        if hasattr(cc, "p_theta"):            # (c-fx32: theta is a word region of W, checked with W below)
            n = int(pc.npar)
            theta = np.ctypeslib.as_array(ctypes.cast(cc.p_theta, ctypes.POINTER(
                np.ctypeslib.as_ctypes_type(pc.theta.dtype))), (n,))
            assert np.array_equal(theta, pc.theta)
        # the whole channel buffers, constants and state: f32 one float buffer from f_phi; fx32 the int32 words W
        # and the int64 kernel plans B
        bufs = (("p_W", "words"), ("p_B", "buf"), ("p_K", "plans")) if hasattr(pc, "words") else \
            ((next(f for f, _ in ch_type._fields_ if f.startswith("p_")), "buf"),)
        for field, attr in bufs:
            want_buf = getattr(pc, attr)
            buf = np.ctypeslib.as_array(ctypes.cast(getattr(cc, field), ctypes.POINTER(
                np.ctypeslib.as_ctypes_type(want_buf.dtype))), (want_buf.size,))
            assert np.array_equal(buf, want_buf), attr
    assert ctypes.addressof(c_chans[0]) == veh.p_crs and ctypes.addressof(c_chans[2]) == veh.p_spd


def test_parameter_table_in_the_image(setups, images):
    """FW_P_* indices of fw_image.h and the image's param_values / param_defaults, read back from the compiled
    FW_IMAGE's bytes: the Python parameter table's order, live values and defaults; the CRC is zlib's."""
    from firmware_py.params import PARAMS
    d, fw = setups["c-f32"]
    header = (c_build.SRC_DIR / "layout.h").read_text()          # committed, from the Python tables
    idx = {m[1]: int(m[2]) for m in re.finditer(r"FW_P_(\w+) = (\d+)", header)}
    assert int(re.search(r"FW_N_PARAMS = (\d+)", header)[1]) == len(PARAMS) == len(idx)
    img = images["c-f32"].Image.from_buffer_copy(FwHost(d).image_bytes())
    for p in PARAMS:
        i = idx[re.sub(r"\W", "_", p.name).upper()]
        assert img.data.param_defaults[i] == p.default and img.data.param_values[i] == fw.params.get(p.name), p.name
    assert img.crc32 == zlib.crc32(bytes(img.data)) and bytes(img) == bytes(images["c-f32"].image)



def test_a_stale_image_is_refused(setups, tmp_path):
    """An image generated for another layout.h (FW_LAYOUT_SHA differs) is not built: regenerate it."""
    from firmware_py.targets.fw_host import build_host_library
    d, _ = setups["c-f32"]
    for name in ("fw_image.h", "fw_image.c"):
        text = (d / name).read_text()
        (tmp_path / name).write_text(re.sub(r'FW_LAYOUT_SHA "\w+"', 'FW_LAYOUT_SHA "0000000000000000"', text))
    with pytest.raises(c_build.NativeBuildError, match="regenerate"):
        build_host_library(tmp_path)


@pytest.mark.parametrize("target", TARGETS)
def test_mcu_image_bytes_are_the_hosts(setups, images, target, tmp_path):
    """FW_IMAGE as arm-none-eabi-gcc lays it out (its .rodata section, 8-aligned) is byte for byte the host's
    and the generator's: the size and CRC fw_init checks hold on the MCU too."""
    _need_arm()
    if shutil.which("arm-none-eabi-objcopy") is None:
        pytest.skip(ARM_LINE)
    d, _ = setups[target]
    obj = _compile("arm-none-eabi-gcc", (M4F if target == "c-f32" else M3) + ["-fdata-sections",
                                                                          BUILD_DEFINES[BUILD[target]]], d,
                   [d / "fw_image.c"], tmp_path)[0]
    out = tmp_path / "image.bin"
    subprocess.run(["arm-none-eabi-objcopy", "-O", "binary", "--only-section=.rodata.FW_IMAGE", str(obj), str(out)],
                   check=True, timeout=60)
    heads = subprocess.run(["arm-none-eabi-objdump", "-h", str(obj)], capture_output=True, text=True).stdout
    assert re.search(r"\.rodata\.FW_IMAGE\s+\w+\s+\w+\s+\w+\s+\w+\s+2\*\*3", heads)      # 8-byte aligned
    assert out.read_bytes() == FwHost(d).image_bytes() == bytes(images[target].image)


# ------------------------------------------------------------------- the same firmware on an emulated Cortex-M
#: (target, board) of the QEMU replays: the f32 build on the M4F, the fx32 build on the M3 and on the M4F
QEMU_RUNS = (("c-f32", "mps2-an386"), ("c-fx32", "mps2-an385"), ("c-fx32", "mps2-an386"))


def _need_qemu():
    from hil_bridge.pil import toolchain
    if toolchain.missing() is not None:
        pytest.skip(ARM_LINE)


@pytest.mark.parametrize("target, board", QEMU_RUNS)
def test_firmware_on_qemu_reproduces_the_host(target, board, tmp_path):
    """The standalone firmware cross-built with the board support of firmware_py/c/mcu (startup.S, mps2.ld,
    platform_mcu.c: hil_bridge.pil.build) and run in QEMU (-icount shift=0) on the frames the native shell saw
    in a 60 s waypoint mission: fw_init accepts the image there, arm and MISSION are accepted, and every tick's
    actuators and telemetry (streamed out of the UART) equal the Python-driven host C shell's bit for bit.
    The budgets of that run: instructions per fw_step (the f32 build within 10 000 on the M4F), flash of the
    firmware (the ELF less the recorded frames) within 64 KiB, RAM (data + bss + stack) within 16 KiB, and the
    painted stack never exhausted."""
    _need_qemu()
    from hil_bridge.pil import budgets, replay
    _, _, fw = mission_setup("waypoints", 0.1, target=target)
    fw_image.write_firmware_image(fw, tmp_path)
    plant, sm = make_plant(2.0)
    ref = run_lockstep(plant, sm, fw, ticks=TICKS, commands=list(MISSION_COMMANDS))
    cmds = [(k, _fw_command(name, value)) for k, name, value in MISSION_COMMANDS]
    rb = replay.build_replay(tmp_path, ref.sensors, ref.fresh, cmds, board, cache_dir=tmp_path / "mcu")
    run = replay.run_replay(rb, tmp_path / "run", 5 + N_TEL, timeout_s=60)
    assert run.status == 0, run.lines
    assert run.init == 0 and run.command_results == [0, 0], run.lines   # fw_init ok; arm, MISSION accepted
    assert run.outputs.shape == (TICKS, 5 + N_TEL)
    if target == "c-f32":
        got = run.outputs.astype(np.float64)                  # float32 -> float64 exact
        assert np.array_equal(got[:, :5], ref.actuators)
        assert np.array_equal(got[:, 5:], ref.telemetry)
    else:
        # the fx32 build's words: the host build of the same C given the same words, word for word (the words'
        # values against the Python-driven shell: test_mission_bit_identical_to_native_shell)
        want = replay.host_outputs(tmp_path, ref.sensors, ref.fresh, cmds, N_TEL)
        assert want.dtype == run.outputs.dtype == np.int32 and np.array_equal(run.outputs, want)
        host = FwHost(tmp_path)
        assert host.init() == 0
        frac = host.telemetry_frac(N_TEL)
        acts = [[fx_to_double(int(q), f) for q, f in zip(r, ACTUATOR_FRAC)] for r in run.outputs[:, :5]]
        # the same flight from quantized sensors: surfaces within 1 mrad, the shaft within 0.5 RPM
        err = np.max(np.abs(np.array(acts) - ref.actuators), axis=0)
        assert np.all(err[:4] < 1e-3) and err[4] < 0.5, err
        assert len(set(run.outputs[:, 5 + vehicle.TELEMETRY_FIELDS.index("x_ft")])) > 100
        assert frac[vehicle.TELEMETRY_FIELDS.index("mode")] == 0
    b = run.budget
    assert b is not None and b.steps == TICKS and b.instr_res == 40
    assert 0 < b.instr_mean <= b.instr_max
    if target == "c-f32":
        assert b.instr_max <= budgets.INSTR_PER_STEP_GOAL, b
    assert 0 < rb.firmware_flash_bytes <= budgets.FLASH_GOAL_BYTES, rb
    assert rb.result.ram_bytes <= budgets.RAM_GOAL_BYTES, rb
    assert 0 < b.stack_unused < b.stack_size == rb.result.stack_bytes


def test_f32_replay_refuses_a_board_without_fpu(setups):
    """The f32 firmware on the Cortex-M3 board (no FPU): refused before any build, with the reason."""
    from hil_bridge.pil import replay
    d, _ = setups["c-f32"]
    with pytest.raises(ValueError, match="has none"):
        replay.build_replay(d, np.zeros((1, 14)), [True], [], "mps2-an385")
