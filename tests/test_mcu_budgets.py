"""The budget and fault lines of the firmware (hil_bridge/pil/budgets.py): parsing and the derived figures."""
import dataclasses

import pytest
from hypothesis import given, strategies as st

from hil_bridge.pil import budgets
from hil_bridge.pil.build import BOARDS, BuildResult

u32 = st.integers(0, 2**32 - 1)


@st.composite
def budget_lines(draw):
    steps = draw(st.integers(0, 10**6))
    worst = draw(u32) if steps else 0
    total = worst + draw(st.integers(0, 2**63)) if steps else 0
    size = draw(st.integers(8, 2**20))
    return budgets.Budget(steps, total, worst, draw(st.integers(1, 100)), draw(st.integers(0, size)), size)


def _line(b):
    return "fw-budget " + " ".join(f"{f.name}={getattr(b, f.name)}" for f in dataclasses.fields(b))


@given(budget_lines())
def test_budget_line_round_trips(b):
    assert budgets.parse_budget_line(_line(b)) == b
    assert budgets.find_budget(["fw-selftest ready", _line(b), "other"]) == b


@pytest.mark.parametrize("line", ["fw-budget steps=1", "fw-budget steps=-1 instr_sum=0 instr_max=0 instr_res=40 "
                                  "stack_unused=0 stack_size=8", "fw-budget steps=1 instr_sum=5 instr_max=6 "
                                  "instr_res=40 stack_unused=0 stack_size=8", "fw-budget steps=1 instr_sum=5 "
                                  "instr_max=5 instr_res=40 stack_unused=9 stack_size=8",
                                  "fw-budget steps=1.5 instr_sum=5 instr_max=5 instr_res=40 stack_unused=0 "
                                  "stack_size=8"])
def test_malformed_budget_line_is_one_clear_error(line):
    with pytest.raises(ValueError, match="budget line"):
        budgets.parse_budget_line(line)


def test_cpu_share_and_goals_by_hand():
    # 6 720 instructions per step at 400 Hz = 2 688 000 instructions/s = 1.6 % of 168e6
    b = budgets.Budget(steps=4, instr_sum=4 * 6720 - 40, instr_max=6720, instr_res=40, stack_unused=1000,
                       stack_size=4096)
    size = BuildResult(elf=None, map=None, board=BOARDS["mps2-an386"], text_bytes=60_000, data_bytes=6_000,
                       bss_bytes=1000, stack_bytes=4096)
    out = budgets.budgets(b, size)
    assert out["cpu_share"]["worst"] == pytest.approx(0.016, rel=1e-12)
    assert out["cpu_share"]["mean"] == pytest.approx((6720 - 10) * 400 / 168e6, rel=1e-12)
    assert out["instructions_per_step"]["unit"] == "instructions, not cycles" and "cycles" in out["cpu_share"]["note"]
    assert out["stack"]["high_water_bytes"] == 3096
    assert out["flash_bytes"] == 66_000 and out["ram_bytes"] == 6000 + 1000 + 4096
    assert out["within_goals"] == {"instructions_per_step": True, "flash": False, "ram": True}
    assert "instructions_per_step" not in budgets.budgets(b, size, instr_goal=False)["within_goals"]
    over = budgets.budgets(b, size, guest_log_lines=["RESERVED 2: unimplemented device write (size 1, offset "
                                                     "0x1efefea8, value 0x00)"])
    assert over["stack"]["overflow_accesses"] == 1 and over["within_goals"]["stack"] is False
    assert budgets.budgets(b, size, guest_log_lines=[])["within_goals"]["stack"] is True
    worse = dataclasses.replace(b, instr_max=10_001, instr_sum=40_000)
    assert budgets.budgets(worse)["within_goals"] == {"instructions_per_step": False}


def test_fault_line():
    f = budgets.parse_fault_line("fw-fault hardfault cfsr=0x00010000 hfsr=0x40000000 pc=0x0000095a")
    assert f == budgets.Fault("hardfault", 0x10000, 0x40000000, 0x95A)
    assert budgets.parse_fault_line("fw-fault hardfault cfsr=0x1 hfsr=0x40000000 pc=0x0000095a") is None
    assert budgets.find_fault(["a", "fw-budget x"]) is None
    assert budgets.describe_fault(f) == ("firmware hardfault at pc=0x0000095a: CFSR=0x00010000 (UNDEFINSTR), "
                                         "HFSR=0x40000000 (FORCED)")
    both = budgets.Fault("hardfault", (1 << 9) | (1 << 15) | (1 << 2), 0, 0)
    assert "(bit2|PRECISERR|BFARVALID)" in budgets.describe_fault(both) and "HFSR=0x00000000 (none)" in \
        budgets.describe_fault(both)


def test_stack_overflow_accesses_counts_only_just_below_ram():
    lines = ["RESERVED 2: unimplemented device write (size 1, offset 0x1efefea8, value 0x00)",    # 0x1ffffea8
             "RESERVED 2: unimplemented device read (size 4, offset 0x1efefffc)",                # 0x1ffffffc
             "RESERVED 2: unimplemented device write (size 4, offset 0x00000010, value 0x1)",   # 0x01010010: wild
             "CMSDK APB UART write: bad offset 0x44"]
    assert budgets.stack_overflow_accesses(lines) == 2
    assert budgets.stack_overflow_accesses([]) == 0
