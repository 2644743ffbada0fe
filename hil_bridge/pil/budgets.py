"""The firmware's budgets: its budget line and its ELF's sizes against the issue's goals.

The firmware ends a run with one line (``plat_report``, decimal integers only: no float formatting on the
board) ``fw-budget steps=<u> instr_sum=<u64> instr_max=<u> instr_res=<u> stack_unused=<u> stack_size=<u>``;
a fault ends it with ``fw-fault <kind> cfsr=0x... hfsr=0x... pc=0x...`` and exit status 3. Instruction
counts are instructions (QEMU ``-icount`` with SysTick), not cycles: the CPU share at 400 Hz on a 168 MHz
part is ``instructions/step x 400 / 168e6``, which assumes one instruction per cycle (a Cortex-M4 needs more
for loads, divisions and taken branches, fewer never).
Goals (issue 14): <= 10 000 instructions per vehicle step on the M4F f32 build, <= 64 KiB flash, <= 16 KiB RAM.
"""
from __future__ import annotations

import dataclasses
import re

__all__ = ["Budget", "Fault", "parse_budget_line", "find_budget", "parse_fault_line", "find_fault", "budgets",
           "stack_overflow_accesses", "describe_fault", "CFSR_BITS", "HFSR_BITS",
           "INSTR_PER_STEP_GOAL", "FLASH_GOAL_BYTES", "RAM_GOAL_BYTES", "STEP_RATE_HZ", "CPU_CLOCK_HZ",
           "UNIT"]

INSTR_PER_STEP_GOAL = 10_000
FLASH_GOAL_BYTES = 64 * 1024
RAM_GOAL_BYTES = 16 * 1024
#: the rate and the part the CPU share is stated for
STEP_RATE_HZ = 400.0
CPU_CLOCK_HZ = 168e6
UNIT = "instructions, not cycles"

_FIELDS = ("steps", "instr_sum", "instr_max", "instr_res", "stack_unused", "stack_size")
_BUDGET = re.compile(r"fw-budget " + " ".join(rf"{f}=(\d+)" for f in _FIELDS))
_FAULT = re.compile(r"fw-fault (\w+) cfsr=0x([0-9a-fA-F]{8}) hfsr=0x([0-9a-fA-F]{8}) pc=0x([0-9a-fA-F]{8})")


@dataclasses.dataclass(frozen=True)
class Budget:
    """The firmware's budget line: step count, instruction sum and worst step, counter resolution, stack."""

    steps: int
    instr_sum: int
    instr_max: int
    instr_res: int
    stack_unused: int
    stack_size: int

    @property
    def instr_mean(self) -> float | None:
        """Instructions per step, mean (``None`` with no step)."""
        return self.instr_sum / self.steps if self.steps else None

    @property
    def stack_high_water(self) -> int:
        """Bytes of the stack ever written (the painted words overwritten)."""
        return self.stack_size - self.stack_unused


@dataclasses.dataclass(frozen=True)
class Fault:
    """The firmware's fault line: the exception, CFSR, HFSR and the stacked PC."""

    kind: str
    cfsr: int
    hfsr: int
    pc: int


def parse_budget_line(line: str) -> Budget:
    """The :class:`Budget` of one ``fw-budget`` line (``ValueError`` naming the line when malformed)."""
    m = _BUDGET.fullmatch(line.strip())
    if m is None:
        raise ValueError(f"not a budget line: {line.strip()[:120]!r}")
    b = Budget(*(int(g) for g in m.groups()))
    if b.stack_unused > b.stack_size or (b.steps == 0 and b.instr_sum) or b.instr_max > b.instr_sum:
        raise ValueError(f"inconsistent budget line: {line.strip()[:120]!r}")
    return b


def find_budget(lines) -> Budget | None:
    """The last budget line among ``lines`` (``report_lines()``), parsed; ``None`` when there is none."""
    for line in reversed(list(lines)):
        if line.startswith("fw-budget "):
            return parse_budget_line(line)
    return None


def parse_fault_line(line: str) -> Fault | None:
    """The :class:`Fault` of one ``fw-fault`` line, else ``None``."""
    m = _FAULT.fullmatch(line.strip())
    if m is None:
        return None
    return Fault(m.group(1), int(m.group(2), 16), int(m.group(3), 16), int(m.group(4), 16))


#: the Configurable Fault Status Register's bits (ARMv7-M ARM B3.2.15): MemManage, BusFault, UsageFault
CFSR_BITS = {0: "IACCVIOL", 1: "DACCVIOL", 3: "MUNSTKERR", 4: "MSTKERR", 5: "MLSPERR", 7: "MMARVALID",
             8: "IBUSERR", 9: "PRECISERR", 10: "IMPRECISERR", 11: "UNSTKERR", 12: "STKERR", 13: "LSPERR",
             15: "BFARVALID", 16: "UNDEFINSTR", 17: "INVSTATE", 18: "INVPC", 19: "NOCP", 24: "UNALIGNED",
             25: "DIVBYZERO"}
#: the HardFault Status Register's bits (B3.2.16)
HFSR_BITS = {1: "VECTTBL", 30: "FORCED", 31: "DEBUGEVT"}


def _bit_names(value: int, names: dict) -> str:
    set_bits = [names.get(b, f"bit{b}") for b in range(32) if value >> b & 1]
    return "|".join(set_bits) if set_bits else "none"


def describe_fault(f: Fault) -> str:
    """One line for the user: the fault, its status bits by name and the PC, e.g. ``firmware hardfault at
    pc=0x00000950: CFSR=0x00010000 (UNDEFINSTR), HFSR=0x40000000 (FORCED)``."""
    return (f"firmware {f.kind} at pc=0x{f.pc:08x}: CFSR=0x{f.cfsr:08x} ({_bit_names(f.cfsr, CFSR_BITS)}), "
            f"HFSR=0x{f.hfsr:08x} ({_bit_names(f.hfsr, HFSR_BITS)})")


def find_fault(lines) -> Fault | None:
    """The first fault line among ``lines``, parsed; ``None`` when there is none."""
    for line in lines:
        f = parse_fault_line(line)
        if f is not None:
            return f
    return None


#: QEMU's unimplemented-device line for the region just below RAM on mps2 ("RESERVED 2" at 0x01010000)
_BELOW_RAM = re.compile(r"RESERVED 2: unimplemented device (?:write|read) \(size (\d+), offset 0x([0-9a-fA-F]+)")
_RESERVED2_BASE = 0x0101_0000
_RAM_BASE = 0x2000_0000
#: how far below RAM an access still counts as the stack's (the bottom 64 KiB; farther is a wild pointer)
_STACK_REACH_BYTES = 0x1_0000


def stack_overflow_accesses(guest_log_lines) -> int:
    """Accesses just below RAM in QEMU's guest-error log (``qemu-guest.log``): a stack that ran off its bottom.

    mps2.ld puts the stack at the bottom of RAM, so an overflow runs into QEMU's unimplemented "RESERVED 2"
    region below 0x20000000 (writes ignored, reads 0) instead of into the firmware's data; each access there is
    logged. 0 for a stack that fit.
    """
    n = 0
    for line in guest_log_lines:
        m = _BELOW_RAM.search(line)
        if m and _RAM_BASE - _STACK_REACH_BYTES <= _RESERVED2_BASE + int(m.group(2), 16) < _RAM_BASE:
            n += 1
    return n


def _share(instr):
    return None if instr is None else instr * STEP_RATE_HZ / CPU_CLOCK_HZ


def budgets(budget: Budget | None, build=None, *, instr_goal: bool = True, guest_log_lines=None) -> dict:
    """The budgets as one JSON-ready dict.

    Parameters
    ----------
    budget : Budget or None
        The run's budget line (``None``: sizes only).
    build : BuildResult, optional
        The ELF's sizes (:func:`hil_bridge.pil.build.build`).
    instr_goal : bool
        Whether the 10 000 instructions per step goal applies (the M4F f32 build).
    guest_log_lines : list of str, optional
        QEMU's guest-error log of the run (``QemuFirmware.guest_log_lines()``): adds the stack's
        ``overflow_accesses`` (:func:`stack_overflow_accesses`).

    Returns
    -------
    dict
        ``instructions_per_step`` (mean, worst, resolution, steps, unit), ``cpu_share`` (mean and worst
        fraction of a 168 MHz part at 400 Hz, at one instruction per cycle), ``stack`` (reserved, high-water,
        unused bytes), ``flash_bytes``/``ram_bytes`` with their sections, ``goals`` and ``within_goals``.
    """
    out = {"unit": UNIT}
    within = {}
    if budget is not None:
        mean = budget.instr_mean
        out["instructions_per_step"] = {"steps": budget.steps, "mean": mean, "worst": budget.instr_max,
                                        "resolution": budget.instr_res, "unit": UNIT}
        out["cpu_share"] = {"rate_hz": STEP_RATE_HZ, "clock_hz": CPU_CLOCK_HZ, "mean": _share(mean),
                            "worst": _share(budget.instr_max),
                            "note": f"{UNIT}: instructions/step x {STEP_RATE_HZ:g} / {CPU_CLOCK_HZ:g}, "
                                    "one instruction per cycle"}
        out["stack"] = {"size_bytes": budget.stack_size, "high_water_bytes": budget.stack_high_water,
                        "unused_bytes": budget.stack_unused}
        if guest_log_lines is not None:
            out["stack"]["overflow_accesses"] = stack_overflow_accesses(guest_log_lines)
            within["stack"] = out["stack"]["overflow_accesses"] == 0 and budget.stack_unused > 0
        if instr_goal:
            within["instructions_per_step"] = budget.instr_max <= INSTR_PER_STEP_GOAL
    if build is not None:
        out["board"] = build.board.name
        out["flash_bytes"] = build.flash_bytes
        out["ram_bytes"] = build.ram_bytes
        out["sections_bytes"] = {"text": build.text_bytes, "data": build.data_bytes, "bss": build.bss_bytes,
                                 "stack": build.stack_bytes}
        within["flash"] = build.flash_bytes <= FLASH_GOAL_BYTES
        within["ram"] = build.ram_bytes <= RAM_GOAL_BYTES
    out["goals"] = {"instructions_per_step_max": INSTR_PER_STEP_GOAL if instr_goal else None,
                    "flash_bytes_max": FLASH_GOAL_BYTES, "ram_bytes_max": RAM_GOAL_BYTES}
    out["within_goals"] = within
    return out
