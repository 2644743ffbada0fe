"""The ARM cross toolchain and QEMU: where each tool is, and one clear line naming the package when one is not.

A missing tool is a :class:`ToolchainError` (a ``ValueError``, so the CLI prints its one line
``hopfield-auv: error: ...`` and exits 2) that names the Debian package holding it and the install line of
every package the processor-in-the-loop runs need (:data:`INSTALL_LINE`). Tools are found on ``PATH`` only.
"""
from __future__ import annotations

import dataclasses
import functools
import os
import shutil
import subprocess

__all__ = ["INSTALL_LINE", "TOOLS", "ToolchainError", "Toolchain", "tool", "find", "missing", "newlib_ok"]

#: the Debian packages of the cross builds and the emulator
INSTALL_LINE = "apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"

#: tool role -> (executable, the Debian package that holds it)
TOOLS = {
    "gcc": ("arm-none-eabi-gcc", "gcc-arm-none-eabi"),
    "size": ("arm-none-eabi-size", "binutils-arm-none-eabi (comes with gcc-arm-none-eabi)"),
    "nm": ("arm-none-eabi-nm", "binutils-arm-none-eabi (comes with gcc-arm-none-eabi)"),
    "objdump": ("arm-none-eabi-objdump", "binutils-arm-none-eabi (comes with gcc-arm-none-eabi)"),
    "qemu": ("qemu-system-arm", "qemu-system-arm"),
}


class ToolchainError(ValueError):
    """A cross tool, newlib or QEMU is missing: one line with the package and the install line."""


@dataclasses.dataclass(frozen=True)
class Toolchain:
    """Absolute paths of the tools (each found on ``PATH``)."""

    gcc: str
    size: str
    nm: str
    objdump: str
    qemu: str


def _missing_line(role: str) -> str:
    exe, package = TOOLS[role]
    return f"{exe} not found on PATH (Debian package {package}); install with: {INSTALL_LINE}"


def tool(role: str) -> str:
    """Absolute path of one tool.

    Parameters
    ----------
    role : str
        A key of :data:`TOOLS` (``gcc``, ``size``, ``nm``, ``objdump``, ``qemu``).

    Raises
    ------
    ToolchainError
        The tool is not on ``PATH``.
    """
    path = shutil.which(TOOLS[role][0])
    if path is None:
        raise ToolchainError(_missing_line(role))
    return path


def find(roles=tuple(TOOLS)) -> Toolchain:
    """Every tool of ``roles`` (the others left empty); the first missing one raises :class:`ToolchainError`."""
    return Toolchain(**{r: (tool(r) if r in roles else "") for r in TOOLS})


@functools.lru_cache(maxsize=8)
def _newlib(gcc: str) -> bool:
    r = subprocess.run([gcc, "-print-file-name=libc_nano.a"], capture_output=True, text=True, timeout=30)
    return os.path.isabs(r.stdout.strip())  # gcc echoes the bare name back when the file is not found


def newlib_ok() -> bool:
    """Whether the cross compiler finds newlib (``libc_nano.a``: memcpy/memset for the firmware)."""
    return _newlib(tool("gcc"))


def missing() -> str | None:
    """The one-line reason when anything the MCU builds and runs need is absent, else ``None`` (test skips)."""
    try:
        find()
        if not newlib_ok():
            return f"newlib for arm-none-eabi not found (Debian package libnewlib-arm-none-eabi); install with: " \
                   f"{INSTALL_LINE}"
    except ToolchainError as exc:
        return str(exc)
    return None
