"""The emulated MCU: the self-test (firmware_py/c/mcu/selftest.c) on both mps2 boards under QEMU.

Independent paths: the instruction count of a known loop (SysTick under ``-icount``) against the loop's
instruction count by construction; the stack high-water mark (painting) against the depth the program
touched; the fault line's PC against the ELF's disassembly at that address; the budget line (semihosting)
against the replies on the serial line; QEMU's end checked by PID; the UART socket checked in /proc/net/tcp.
"""
import os
import pathlib
import re
import subprocess
import sys
import time

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from hil_bridge.pil import budgets, build, qemu, toolchain

_MISSING = toolchain.missing()
# absent tools: skip, the reason naming the package and the install line
pytestmark = [pytest.mark.process, pytest.mark.skipif(_MISSING is not None, reason=_MISSING or "")]
ROOT = pathlib.Path(__file__).resolve().parents[1]
BOARDS = tuple(build.BOARDS)
#: what the self-test's own call frames take beyond the bytes it touches (measured 96 at depth 0; bound)
FRAME_BYTES_MAX = 256
#: instructions between the two SysTick reads outside the loop itself (disassembly of known_loop and
#: plat_instr, gcc 12.2 -O2: 9 after the first read, 2 before the loop, the call, 3 up to the second read)
LOOP_OVERHEAD = 15
#: instructions of one SysTick interrupt's handler (ldr, ldr, adds, str, bx)
WRAP_HANDLER = 5


@pytest.fixture(scope="module")
def elfs(tmp_path_factory):
    cache = tmp_path_factory.mktemp("mcu-cache")
    return {b: build.build([build.MCU_DIR / "selftest.c"], board=b, name="selftest", cache_dir=cache)
            for b in BOARDS}


class Session:
    """The self-test under QEMU with the plant's end of its UART."""

    def __init__(self, elf, board, run_dir):
        self.fw = qemu.start_qemu(elf, board, run_dir)
        self.sock = qemu.connect_uart(self.fw.port)
        self.sock.settimeout(10.0)
        self.rx = self.sock.makefile("rb")

    def ask(self, line: bytes) -> bytes:
        self.sock.sendall(line + b"\n")
        return self.rx.readline()

    def close(self):
        self.rx.close()
        self.sock.close()
        self.fw.stop()


@pytest.fixture(params=BOARDS)
def session(request, elfs, tmp_path):
    s = Session(elfs[request.param].elf, request.param, tmp_path)
    s.board = request.param
    s.elf = elfs[request.param]
    yield s
    s.close()


def _kv(reply: bytes) -> dict:
    return {k.decode(): int(v) for k, v in re.findall(rb"(\w+)=(\d+)", reply)}


def test_boots_and_echoes_over_loopback(session):
    payloads = [b"ehello", b"e" + bytes(range(32, 127)), b"e" + b"x" * 250]
    for p in payloads:
        assert session.ask(p) == p + b"\n"
    assert session.ask(b"zzz") == b"? unknown\n"
    lines = session.fw.report_lines()
    assert lines[0] == f"fw-selftest ready fpu={int(build.BOARDS[session.board].fpu)}", lines
    # every TCP socket QEMU holds (the listener, the plant's connection) is on 127.0.0.1
    local = _tcp_local_addresses(session.fw.pid)
    assert f"127.0.0.1:{session.fw.port}" in local and all(a.startswith("127.0.0.1:") for a in local), local


def _tcp_local_addresses(pid: int) -> set:
    """Local addresses of the TCP sockets (IPv4 and IPv6) process ``pid`` holds, as ``host:port``."""
    fd_dir = pathlib.Path(f"/proc/{pid}/fd")
    inodes = {os.readlink(fd_dir / fd)[len("socket:["):-1] for fd in os.listdir(fd_dir)
              if os.readlink(fd_dir / fd).startswith("socket:[")}
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for row in pathlib.Path(table).read_text().splitlines()[1:]:
            f = row.split()
            if f[9] in inodes:
                addr, port = f[1].split(":")
                host = (".".join(str(int(addr[i:i + 2], 16)) for i in (6, 4, 2, 0)) if len(addr) == 8
                        else f"[{addr}]")
                out.add(f"{host}:{int(port, 16)}")
    return out


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(payload=st.binary(max_size=250).map(lambda b: b.replace(b"\n", b"")))
def test_the_link_is_8_bit_clean(session, payload):
    # every byte value but the line end comes back unchanged (the DBC framing is binary)
    assert session.ask(b"e" + payload) == b"e" + payload + b"\n"


def test_the_reset_handler_copies_data(session):
    # the .data image sits at its load address in flash (the ELF's physical address, where QEMU puts it);
    # its run address in RAM holds the value only after the reset handler's copy
    phdrs = subprocess.run([toolchain.tool("objdump"), "-p", str(session.elf.elf)], capture_output=True,
                           text=True, check=True).stdout
    loads = re.findall(r"LOAD off\s+\S+ vaddr (0x[0-9a-f]+) paddr (0x[0-9a-f]+)", phdrs)
    assert any(int(v, 16) >= 0x2000_0000 and int(pa, 16) < 0x0040_0000 for v, pa in loads), phdrs
    assert session.ask(b"d") == b"d data=0xc0ffee42 bss=0x00000000\n"


def test_single_precision_multiply_on_each_board(session):
    # 1.5f * 2.25f = 3.375f = 0x40580000: the FPU (enabled by the reset handler) on the M4F, libgcc on the M3
    assert session.ask(b"m") == b"m bits=0x40580000\n"


@pytest.mark.parametrize("n", [1, 1013, 50_000, 1_000_003])
def test_instruction_count_of_a_known_loop(session, n):
    kv = _kv(session.ask(b"l%d" % n))
    res = kv["res"]
    assert res == 40 and kv["n"] == n
    # the loop is 2 instructions per iteration; the difference of two reads quantized to res is within res
    assert abs(kv["instr"] - (2 * n + LOOP_OVERHEAD)) <= res, kv
    assert kv["instr"] % res == 0


def test_instruction_count_differences_are_exact_to_the_resolution(session):
    a, b = (_kv(session.ask(b"l%d" % n))["instr"] for n in (10_000, 310_000))
    assert abs((b - a) - 2 * 300_000) <= 2 * 40, (a, b)     # each of the two within res


def test_counter_extension_across_systick_wraps(elfs, tmp_path):
    # a build whose SysTick wraps every 1 024 ticks (40 960 instructions): 2 000 000 instructions cross 48
    # wraps, each counted by the SysTick interrupt (its handler's few instructions are counted too)
    res = build.build([build.MCU_DIR / "selftest.c"], board="mps2-an386", name="selftest-wrap",
                      defines=("MCU_SYSTICK_RELOAD=1023",), cache_dir=tmp_path / "c")
    s = Session(res.elf, "mps2-an386", tmp_path / "run")
    try:
        n = 1_000_000
        wraps = 2 * n // (1024 * 40)
        kv = _kv(s.ask(b"l%d" % n))
        assert abs(kv["instr"] - (2 * n + LOOP_OVERHEAD + wraps * WRAP_HANDLER)) <= 40, kv
    finally:
        s.close()


def test_stack_high_water_moves_with_the_touched_depth(session):
    size = session.elf.stack_bytes
    prev_unused = None
    for depth in (0, 500, 1500, 3000):
        kv = _kv(session.ask(b"s%d" % depth))
        assert kv["size"] == size == build.DEFAULT_STACK_BYTES and kv["n"] == depth
        high = size - kv["unused"]
        assert depth <= high <= depth + FRAME_BYTES_MAX, kv
        if prev_unused is not None:
            assert kv["unused"] < prev_unused
        prev_unused = kv["unused"]
    # the high-water mark stays: a shallower touch afterwards does not give stack back
    assert _kv(session.ask(b"s100"))["unused"] == prev_unused
    assert budgets.stack_overflow_accesses(session.fw.guest_log_lines()) == 0


def test_a_stack_overflow_shows_in_the_paint_and_the_guest_log(session):
    assert session.fw.guest_log_lines() == []
    assert session.ask(b"o") == b"o unused=0\n"
    assert session.ask(b"ehi") == b"ehi\n"              # it ran off the bottom of RAM, not into the data
    # at least the 256 bytes beyond the stack were written below 0x20000000, one logged write each
    assert budgets.stack_overflow_accesses(session.fw.guest_log_lines()) >= 256


def test_budget_line_agrees_with_the_link_and_exit_status(session):
    counts = [_kv(session.ask(b"l%d" % n))["instr"] for n in (100, 2000, 777)]
    session.sock.sendall(b"q5\n")
    assert session.fw.wait(10) == 5
    b = budgets.find_budget(session.fw.report_lines())
    assert b is not None and b.steps == 3 and b.instr_sum == sum(counts) and b.instr_max == max(counts)
    assert b.instr_res == 40 and b.stack_size == session.elf.stack_bytes and 0 < b.stack_unused < b.stack_size
    out = budgets.budgets(b, session.elf)
    assert out["flash_bytes"] == session.elf.text_bytes + session.elf.data_bytes
    assert out["ram_bytes"] == session.elf.data_bytes + session.elf.bss_bytes + session.elf.stack_bytes


def test_hardfault_gives_the_fault_line_exit_3_and_qemu_ends(session):
    assert session.ask(b"ehi") == b"ehi\n"
    session.sock.sendall(b"f\n")
    assert session.fw.wait(10) == 3
    lines = session.fw.report_lines()
    f = budgets.find_fault(lines)
    assert f is not None and f.kind == "hardfault", lines
    assert f.cfsr == 0x0001_0000, hex(f.cfsr)      # UFSR.UNDEFINSTR: the undefined instruction
    assert f.hfsr == 0x4000_0000, hex(f.hfsr)      # HFSR.FORCED: the usage fault escalated
    assert "(UNDEFINSTR)" in budgets.describe_fault(f) and "(FORCED)" in budgets.describe_fault(f)
    # the stacked PC is the udf instruction in the ELF
    dis = subprocess.run([toolchain.tool("objdump"), "-d", f"--start-address={f.pc:#x}",
                          f"--stop-address={f.pc + 2:#x}", str(session.elf.elf)], capture_output=True,
                         text=True, check=True).stdout
    assert re.search(rf"^\s*{f.pc:x}:\s+de00\s+udf", dis, re.M), dis
    with pytest.raises(ProcessLookupError):
        os.kill(session.fw.pid, 0)


def test_a_hang_is_stopped_by_pid(session):
    assert session.ask(b"ehi") == b"ehi\n"
    session.sock.sendall(b"h\n")
    assert session.fw.wait(0.5) is None          # the guest spins: QEMU does not end by itself
    pid = session.fw.pid
    assert pathlib.Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0].endswith(b"qemu-system-arm")
    t0 = time.monotonic()
    session.fw.stop()
    assert time.monotonic() - t0 <= 5.0
    assert session.fw.poll() is not None
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    session.fw.stop()                             # idempotent


def test_missing_tools_name_the_package_and_install_line(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))
    for role, (exe, package) in toolchain.TOOLS.items():
        with pytest.raises(toolchain.ToolchainError) as e:
            toolchain.tool(role)
        msg = str(e.value)
        assert "\n" not in msg and exe in msg and package.split()[0] in msg and toolchain.INSTALL_LINE in msg
    assert toolchain.INSTALL_LINE in toolchain.missing()
    with pytest.raises(toolchain.ToolchainError):
        build.build([build.MCU_DIR / "selftest.c"], cache_dir=tmp_path)
    with pytest.raises(toolchain.ToolchainError):
        qemu.start_qemu(tmp_path / "x.elf", "mps2-an386", tmp_path)


def test_missing_tools_cli_line_and_exit_2(tmp_path):
    env = dict(os.environ, PATH=str(tmp_path))
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_mcu.py")], capture_output=True,
                       text=True, env=env, timeout=60)
    assert r.returncode == 2 and r.stdout == "", r
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("bench_mcu: error: arm-none-eabi-gcc not found")
    assert toolchain.INSTALL_LINE in r.stderr


def test_platform_and_library_bring_no_double_code(elfs):
    # the startup, the board hooks, libc_nano's memcpy/memset and libgcc add no soft-double helper to an ELF
    for board, res in elfs.items():
        assert build.soft_double_helpers(res.elf) == [], board
        names = {n for _, n in build.symbols(res.elf)}
        assert {"Reset_Handler", "HardFault_Handler", "SysTick_Handler", "__vectors", "main"} <= names
        assert ("__aeabi_fmul" in names) is (not build.BOARDS[board].fpu), board   # the M3 multiplies in libgcc
        assert res.flash_bytes <= budgets.FLASH_GOAL_BYTES and res.ram_bytes <= budgets.RAM_GOAL_BYTES


def test_build_artifacts_copy_into_a_run_dir(elfs, tmp_path):
    res = elfs["mps2-an386"]
    elf, mapf = res.copy_into(tmp_path / "run")
    assert elf.read_bytes() == res.elf.read_bytes() and elf.read_bytes()[:4] == b"\x7fELF"
    assert "Memory Configuration" in mapf.read_text() and "Reset_Handler" in mapf.read_text()


def test_soft_double_helpers_found_by_nm(tmp_path):
    src = tmp_path / "d.c"
    src.write_text("float f(float x) { return x * 3.0f; }\ndouble g(double x) { return x * 3.0; }\n")
    for board in BOARDS:
        (o,) = build.compile_objects([src], board=board, out_dir=tmp_path / board)
        assert build.soft_double_helpers(o) == ["__aeabi_dmul"], board
    src.write_text("float f(float x) { return x * 3.0f; }\n")
    (o,) = build.compile_objects([src], board="mps2-an386", out_dir=tmp_path / "f")
    assert build.soft_double_helpers(o) == []


def test_build_errors_are_warnings_as_errors(tmp_path):
    src = tmp_path / "w.c"
    src.write_text("int main(void) { int unused; return 0; }\n")
    with pytest.raises(RuntimeError, match="unused"):
        build.build([src], cache_dir=tmp_path / "c")


def test_a_taken_port_and_a_non_elf_are_clear_errors(elfs, tmp_path):
    res = elfs["mps2-an385"]
    fw = qemu.start_qemu(res.elf, "mps2-an385", tmp_path / "a")
    try:
        with pytest.raises(RuntimeError, match="Address already in use"):
            qemu.start_qemu(res.elf, "mps2-an385", tmp_path / "b", port=fw.port)
        assert fw.poll() is None                 # the first one is untouched
    finally:
        fw.stop()
    assert fw.poll() is not None
    not_elf = tmp_path / "fw.bin"
    not_elf.write_bytes(b"\0" * 64)
    with pytest.raises(ValueError, match="not an ELF"):
        qemu.start_qemu(not_elf, "mps2-an385", tmp_path / "c")
    with pytest.raises(ValueError, match="unknown board"):
        qemu.start_qemu(res.elf, "mps2-an999", tmp_path / "d")


def test_qemu_does_not_outlive_a_caller_that_forgets_it(elfs, tmp_path):
    code = ("import sys; from hil_bridge.pil import qemu; "
            "fw = qemu.start_qemu(sys.argv[1], 'mps2-an385', sys.argv[2]); print(fw.pid, flush=True)")
    r = subprocess.run([sys.executable, "-c", code, str(elfs["mps2-an385"].elf), str(tmp_path)],
                       capture_output=True, text=True, timeout=60, check=True)
    pid = int(r.stdout.split()[0])
    deadline = time.monotonic() + 5
    while pathlib.Path(f"/proc/{pid}").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not pathlib.Path(f"/proc/{pid}").exists() or b"qemu" not in pathlib.Path(f"/proc/{pid}/cmdline").read_bytes()


def _cpu_s(pid: int) -> float:
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")     # utime + stime


def test_an_idle_guest_costs_no_host_cpu_and_polling_still_works(elfs, tmp_path):
    # the default build waits for the link in WFI: QEMU sleeps; the polling build (MCU_WFI_IDLE=0) spins
    polling = build.build([build.MCU_DIR / "selftest.c"], board="mps2-an386", name="selftest-poll",
                          defines=("MCU_WFI_IDLE=0",), cache_dir=tmp_path / "c")
    for res, idle in ((elfs["mps2-an386"], True), (polling, False)):
        s = Session(res.elf, "mps2-an386", tmp_path / ("wfi" if idle else "poll"))
        try:
            assert s.ask(b"ehi") == b"ehi\n"
            c0 = _cpu_s(s.fw.pid)
            time.sleep(1.0)
            used = _cpu_s(s.fw.pid) - c0
            assert (used < 0.05) if idle else (used > 0.05), used
            assert abs(_kv(s.ask(b"l1000"))["instr"] - (2000 + LOOP_OVERHEAD)) <= 40
        finally:
            s.close()
