"""Cross builds of the C firmware for the emulated boards: one ELF, its map file and its sizes, cached.

Boards (QEMU 7.2): ``mps2-an386``, a Cortex-M4F (``-mcpu=cortex-m4 -mthumb -mfloat-abi=hard
-mfpu=fpv4-sp-d16``: the f32 and fx32 builds), and ``mps2-an385``, a Cortex-M3 with no FPU (``-mcpu=cortex-m3
-mthumb -mfloat-abi=soft``: fx32). Every build: ``-O2 -std=c99 -ffp-contract=off`` (no fused multiply-add, so
the x86 host and the ARM give the same bits), ``-fno-math-errno`` (no errno on the board: sqrtf is the VSQRT
instruction on the M4F), ``-Wall -Wextra -Werror``, sections per function and data with ``--gc-sections``,
``-nostartfiles -nostdlib`` with the repo's startup (``firmware_py/c/mcu/startup.S``), linker script
(``mps2.ld``) and board hooks (``platform_mcu.c``); newlib's ``libc_nano`` and ``libm`` only for what the code
calls (memcpy/memset, sqrtf on the M3), libgcc for the helpers the core lacks (there is no printf, so no double
code comes from the library).

Sizes from ``arm-none-eabi-size -A``: flash = text (code, constants, the vector table) + data (its load
image), RAM = data + bss + the reserved stack. The cache is ``$HOPFIELD_AUV_CACHE/mcu`` (see
:mod:`firmware_py.targets.c_build`), one directory per hash of sources, headers, flags, board and compiler.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pathlib
import re
import shutil
import subprocess
import tempfile

from firmware_py.targets.c_build import SRC_DIR as C_DIR
from firmware_py.targets.c_build import _cache_dir

from . import toolchain

__all__ = ["Board", "BOARDS", "BuildResult", "MCU_DIR", "CFLAGS", "build", "compile_objects", "get_board",
           "symbols", "soft_double_helpers", "DEFAULT_STACK_BYTES"]

MCU_DIR = C_DIR / "mcu"
#: compiler flags of every board (the board's CPU flags come first)
CFLAGS = ("-O2", "-std=c99", "-ffp-contract=off", "-fno-math-errno", "-Wall", "-Wextra", "-Werror",
          "-ffunction-sections", "-fdata-sections")
_LINK = ("-nostartfiles", "-nostdlib", "-Wl,--gc-sections")
_LIBS = ("-Wl,--start-group", "-lc_nano", "-lm", "-lgcc", "-Wl,--end-group")
_PLATFORM_SOURCES = (MCU_DIR / "startup.S", MCU_DIR / "platform_mcu.c")
_LINKER_SCRIPT = MCU_DIR / "mps2.ld"
#: bytes of stack the linker script reserves unless told otherwise
DEFAULT_STACK_BYTES = 4096


@dataclasses.dataclass(frozen=True)
class Board:
    """An emulated board: its QEMU machine and the compiler's CPU flags."""

    name: str
    cpu: str
    fpu: bool
    cpu_flags: tuple

    @property
    def machine(self) -> str:
        """The QEMU ``-M`` machine name."""
        return self.name


BOARDS = {
    "mps2-an386": Board("mps2-an386", "cortex-m4", True,
                        ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16")),
    "mps2-an385": Board("mps2-an385", "cortex-m3", False, ("-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft")),
}


def get_board(board) -> Board:
    """A :class:`Board` from itself or its name (``ValueError`` naming the boards otherwise)."""
    if isinstance(board, Board):
        return board
    try:
        return BOARDS[board]
    except KeyError:
        raise ValueError(f"unknown board {board!r}: one of {', '.join(BOARDS)}") from None


@dataclasses.dataclass(frozen=True)
class BuildResult:
    """A linked firmware: files and ``arm-none-eabi-size -A`` figures in bytes."""

    elf: pathlib.Path
    map: pathlib.Path
    board: Board
    text_bytes: int
    data_bytes: int
    bss_bytes: int
    stack_bytes: int

    @property
    def flash_bytes(self) -> int:
        """Flash: code and constants plus the load image of .data."""
        return self.text_bytes + self.data_bytes

    @property
    def ram_bytes(self) -> int:
        """RAM: .data + .bss + the reserved stack."""
        return self.data_bytes + self.bss_bytes + self.stack_bytes

    def copy_into(self, run_dir) -> tuple:
        """Copy the ELF and the map file into a run directory (as they are named here); their new paths."""
        run_dir = pathlib.Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        return tuple(pathlib.Path(shutil.copy2(f, run_dir / f.name)) for f in (self.elf, self.map))


def _headers(dirs) -> list:
    out = []
    for d in dirs:
        out.extend(sorted(pathlib.Path(d).glob("*.h")))
    return out


def _key(gcc: str, board: Board, files, flags) -> str:
    h = hashlib.sha256()
    for f in files:
        h.update(str(f).encode())
        h.update(pathlib.Path(f).read_bytes())
    h.update("\0".join(flags).encode())
    h.update(board.name.encode())
    h.update(subprocess.run([gcc, "--version"], capture_output=True, text=True, timeout=30).stdout.encode())
    return h.hexdigest()[:20]


def _run(cmd, what: str) -> str:
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=300)
    if r.returncode != 0:
        err = r.stderr.strip() or r.stdout.strip()
        raise RuntimeError(f"{what} failed ({r.returncode}): {err}")
    return r.stdout


def _sizes(elf: pathlib.Path) -> dict:
    """Section sizes from ``arm-none-eabi-size -A -d``: text, data, bss, stack (bytes)."""
    out = _run([toolchain.tool("size"), "-A", "-d", elf], "arm-none-eabi-size")
    sec = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0].startswith(".") and parts[1].isdigit():
            sec[parts[0]] = int(parts[1])
    return {"text": sec.get(".text", 0) + sec.get(".ARM.exidx", 0), "data": sec.get(".data", 0),
            "bss": sec.get(".bss", 0), "stack": sec.get(".stack", 0)}


def build(sources, include_dirs=(), board="mps2-an386", *, name: str = "fw", defines=(), extra_cflags=(),
          stack_bytes: int = DEFAULT_STACK_BYTES, cache_dir=None) -> BuildResult:
    """Cross-build and link C sources with the startup, linker script and board hooks of the mps2 boards.

    Parameters
    ----------
    sources : sequence of path-like
        The program's C files (``main`` among them); the board's startup and hooks are added.
    include_dirs : sequence of path-like
        ``-I`` directories; :file:`firmware_py/c` (``platform.h``) is always one.
    board : str or Board
        ``mps2-an386`` (Cortex-M4F) or ``mps2-an385`` (Cortex-M3).
    name : str
        Stem of the ELF and map file.
    defines : sequence of str
        ``NAME`` or ``NAME=VALUE`` for ``-D``.
    extra_cflags : sequence of str
        More compiler flags (``-Wdouble-promotion`` for the f32 build).
    stack_bytes : int
        Stack the linker reserves (a multiple of 8).
    cache_dir : path-like, optional
        Where the build directories go (default ``$HOPFIELD_AUV_CACHE/mcu``).

    Returns
    -------
    BuildResult
        ELF, map file, sizes.

    Raises
    ------
    ToolchainError
        ``arm-none-eabi-gcc`` or ``-size`` missing.
    RuntimeError
        The compiler or linker failed (its message in the error).
    """
    b = get_board(board)
    if stack_bytes <= 0 or stack_bytes % 8:
        raise ValueError(f"stack_bytes must be a positive multiple of 8, got {stack_bytes}")
    gcc = toolchain.tool("gcc")
    toolchain.tool("size")
    incs = [C_DIR, *[pathlib.Path(d) for d in include_dirs]]
    srcs = [*(pathlib.Path(s) for s in sources), *_PLATFORM_SOURCES]
    flags = (*b.cpu_flags, *CFLAGS, *extra_cflags, *(f"-D{d}" for d in defines))
    ldflags = (*_LINK, "-T", str(_LINKER_SCRIPT), f"-Wl,--defsym=__stack_size={stack_bytes}")
    key = _key(gcc, b, [*srcs, *_headers(incs + [s.parent for s in srcs]), _LINKER_SCRIPT], flags + ldflags)
    root = pathlib.Path(cache_dir) if cache_dir is not None else _cache_dir() / "mcu"
    out = root / f"{name}-{b.name}-{key}"
    elf, mapf, meta = out / f"{name}.elf", out / f"{name}.map", out / "size.json"
    if not meta.exists():
        root.mkdir(parents=True, exist_ok=True)
        tmp = pathlib.Path(tempfile.mkdtemp(prefix=out.name + ".", dir=root))
        try:
            _run([gcc, *flags, *(f"-I{d}" for d in incs), *ldflags, f"-Wl,-Map={tmp / mapf.name}",
                  "-o", tmp / elf.name, *srcs, *_LIBS], f"arm-none-eabi-gcc ({b.name})")
            (tmp / meta.name).write_text(json.dumps(_sizes(tmp / elf.name)))
            try:
                os.replace(tmp, out)    # atomic: a concurrent builder leaves one complete directory
            except OSError:
                if not meta.exists():
                    raise
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    s = json.loads(meta.read_text())
    return BuildResult(elf, mapf, b, s["text"], s["data"], s["bss"], s["stack"])


def compile_objects(sources, include_dirs=(), board="mps2-an386", *, out_dir, defines=(),
                    extra_cflags=()) -> list:
    """Compile C sources to objects (no link) with a board's flags: what ``nm`` checks read.

    Returns
    -------
    list of pathlib.Path
        One ``.o`` per source in ``out_dir``.
    """
    b = get_board(board)
    gcc = toolchain.tool("gcc")
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    incs = [C_DIR, *[pathlib.Path(d) for d in include_dirs]]
    objs = []
    for s in map(pathlib.Path, sources):
        o = out_dir / (s.stem + ".o")
        _run([gcc, *b.cpu_flags, *CFLAGS, *extra_cflags, *(f"-D{d}" for d in defines),
              *(f"-I{d}" for d in incs), "-c", "-o", o, s], f"arm-none-eabi-gcc ({b.name}) {s.name}")
        objs.append(o)
    return objs


def symbols(path) -> list:
    """``arm-none-eabi-nm`` of an object or ELF: ``(type letter, name)`` per symbol (``U`` = undefined)."""
    out = _run([toolchain.tool("nm"), path], "arm-none-eabi-nm")
    rows = []
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2:
            rows.append((parts[-2], parts[-1]))
    return rows


#: libgcc's double-precision helpers: the run-time ABI names (``__aeabi_dadd``, ``__aeabi_f2d``, ...) and the
#: GCC names behind them in an ELF (``__adddf3``, ``__extendsfdf2``, ``__fixdfsi``, ...)
_SOFT_DOUBLE = re.compile(r"__aeabi_(d\w+|\w+2d)|__\w*df\w*")


def soft_double_helpers(path) -> list:
    """The soft-double helpers an object references or an ELF holds (sorted names; empty = single precision)."""
    return sorted({n for _, n in symbols(path) if _SOFT_DOUBLE.fullmatch(n)})
