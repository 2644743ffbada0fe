"""The firmware under QEMU: start it on an mps2 board with its UART on a 127.0.0.1 socket, watch it, stop it.

``start_qemu`` runs ``qemu-system-arm -M <board> -kernel fw.elf`` with UART0 as a TCP server on 127.0.0.1 (a free
port unless one is given; ``wait=on``: the guest starts only when the plant connects; ``nodelay=on``: QEMU
writes the UART byte by byte, and with Nagle's algorithm each reply would wait for the peer's delayed ACK,
about 40 ms), ``-icount shift=0`` (1 ns of virtual time per instruction, so SysTick counts instructions:
``plat_instr``), ``-nographic -monitor none``, semihosting on, its output (``plat_report``: the budget and
fault lines) into ``semihost.txt`` of the run directory, QEMU's own messages into ``qemu.log`` and its
guest errors (an access to an unimplemented region, such as a stack run off the bottom of RAM) into
``qemu-guest.log``.

The returned :class:`QemuFirmware` is the ``FirmwareProcess`` of the PIL link: ``pid``, ``port``, ``poll``,
``wait``, ``stop`` (SIGTERM, then SIGKILL, by PID, bounded, idempotent) and ``report_lines``. A guest that
hangs is the caller's to bound: it waits with a timeout and calls ``stop``, which never leaves QEMU running.
"""
from __future__ import annotations

import atexit
import os
import pathlib
import signal
import socket
import subprocess
import time
import weakref

from . import toolchain
from .build import get_board

__all__ = ["QemuFirmware", "start_qemu", "connect_uart", "free_port", "qemu_argv", "SEMIHOST_FILE", "LOG_FILE",
           "GUEST_LOG_FILE"]

SEMIHOST_FILE = "semihost.txt"
LOG_FILE = "qemu.log"
#: QEMU's guest-error log (-d guest_errors,unimp): accesses to unimplemented regions, such as a stack that ran
#: off the bottom of RAM (mps2.ld puts the stack there), and bad register accesses
GUEST_LOG_FILE = "qemu-guest.log"
#: the line QEMU prints (to its log) once it listens and waits for the plant
_LISTENING = "waiting for connection"
_PORT_TAKEN = ("Address already in use", "Failed to bind")
#: the QEMUs this interpreter started and has not stopped: stopped at exit, so none outlives a failed caller
_LIVE = weakref.WeakSet()


@atexit.register
def _stop_all() -> None:
    for fw in list(_LIVE):
        fw.stop()


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (QEMU binds it next; a lost race is retried)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int, pid: int) -> bool:
    """Whether process ``pid`` listens on 127.0.0.1:``port`` (Linux ``/proc``; False elsewhere): the fallback
    when a QEMU version words its "waiting for connection" line differently (probing with a connect would take
    the plant's place; the socket must be QEMU's own, not another process's on a port given to us)."""
    want = f"0100007F:{port:04X}"
    try:
        rows = [r.split() for r in pathlib.Path("/proc/net/tcp").read_text().splitlines()[1:]]
        inodes = {r[9] for r in rows if len(r) > 9 and r[1] == want and r[3] == "0A"}
        if not inodes:
            return False
        fd_dir = pathlib.Path(f"/proc/{pid}/fd")
        links = {os.readlink(fd_dir / fd) for fd in os.listdir(fd_dir)}
    except OSError:
        return False
    return any(f"socket:[{i}]" in links for i in inodes)


def qemu_argv(qemu: str, elf, board, port: int, run_dir, *, icount: bool = True) -> list:
    """The QEMU command line of :func:`start_qemu` (loopback only: ``host=127.0.0.1``)."""
    b = get_board(board)
    run_dir = pathlib.Path(run_dir)
    argv = [qemu, "-M", b.machine, "-nographic", "-monitor", "none",
            "-chardev", f"socket,id=uart0,host=127.0.0.1,port={int(port)},server=on,wait=on,nodelay=on",
            "-serial", "chardev:uart0",
            "-chardev", f"file,id=semihost,path={run_dir / SEMIHOST_FILE}",
            "-semihosting-config", "enable=on,target=native,chardev=semihost",
            "-d", "guest_errors,unimp", "-D", str(run_dir / GUEST_LOG_FILE),
            "-kernel", str(elf)]
    if icount:
        argv[3:3] = ["-icount", "shift=0"]
    return argv


class QemuFirmware:
    """A firmware running under QEMU (the ``FirmwareProcess`` of the PIL link).

    Attributes
    ----------
    pid : int
        QEMU's process id.
    port : int
        The TCP port on 127.0.0.1 where the board's UART0 listens (the plant connects).
    run_dir : pathlib.Path
        Where ``semihost.txt`` and ``qemu.log`` are.
    argv : list of str
        The QEMU command line.
    """

    def __init__(self, proc: subprocess.Popen, port: int, run_dir: pathlib.Path, argv: list, log):
        self._proc = proc
        self._log = log
        self.pid = proc.pid
        self.port = port
        self.run_dir = run_dir
        self.argv = argv
        _LIVE.add(self)

    def poll(self) -> int | None:
        """QEMU's exit status (the guest's ``plat_exit`` status) if it ended, else ``None``."""
        return self._proc.poll()

    def wait(self, timeout_s: float) -> int | None:
        """Wait at most ``timeout_s`` for the end; the exit status, or ``None`` if still running."""
        try:
            return self._proc.wait(timeout=max(0.0, timeout_s))
        except subprocess.TimeoutExpired:
            return None

    def stop(self) -> None:
        """End QEMU by PID: SIGTERM, up to 3 s, then SIGKILL, up to 2 s more; idempotent, never raises."""
        if self._proc.poll() is None:
            for sig, grace_s in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 2.0)):
                try:
                    os.kill(self.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    self._proc.wait(timeout=grace_s)
                    break
                except subprocess.TimeoutExpired:
                    continue
        if not self._log.closed:
            self._log.close()
        _LIVE.discard(self)

    def report_lines(self) -> list:
        """The lines the firmware reported so far (semihosting, ``semihost.txt``); a partial last line is left out."""
        try:
            text = (self.run_dir / SEMIHOST_FILE).read_text(errors="replace")
        except FileNotFoundError:
            return []
        lines = text.split("\n")
        return lines[:-1]

    def guest_log_lines(self) -> list:
        """QEMU's guest-error lines (``qemu-guest.log``): empty for a well-behaved firmware."""
        try:
            return (self.run_dir / GUEST_LOG_FILE).read_text(errors="replace").splitlines()
        except FileNotFoundError:
            return []

    def log_text(self) -> str:
        """QEMU's own messages (``qemu.log``)."""
        try:
            return (self.run_dir / LOG_FILE).read_text(errors="replace")
        except FileNotFoundError:
            return ""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def start_qemu(elf, board, run_dir, *, port: int = 0, icount: bool = True,
               listen_timeout_s: float = 10.0) -> QemuFirmware:
    """Start the firmware under QEMU, listening on 127.0.0.1 for the plant; returns once QEMU listens.

    Parameters
    ----------
    elf : path-like
        The linked firmware (:func:`hil_bridge.pil.build.build`).
    board : str or Board
        ``mps2-an386`` or ``mps2-an385``.
    run_dir : path-like
        Created if absent; gets ``semihost.txt`` and ``qemu.log``.
    port : int
        TCP port on 127.0.0.1; 0 picks a free one (retried if another process takes it first).
    icount : bool
        ``-icount shift=0`` (instruction counting); off, SysTick follows the host's clock.
    listen_timeout_s : float
        How long QEMU may take to listen.

    Raises
    ------
    ToolchainError
        ``qemu-system-arm`` is not on PATH.
    RuntimeError
        QEMU ended or did not listen in time (its log's last line in the message; QEMU stopped).
    """
    qemu = toolchain.tool("qemu")
    elf = pathlib.Path(elf)
    if not elf.is_file():
        raise ValueError(f"firmware ELF {elf} not found")
    with open(elf, "rb") as f:
        if f.read(4) != b"\x7fELF":        # QEMU would load any other file as a raw image and run it
            raise ValueError(f"firmware {elf} is not an ELF file")
    run_dir = pathlib.Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    for _attempt in range(5 if port == 0 else 1):
        p = port or free_port()
        argv = qemu_argv(qemu, elf, board, p, run_dir, icount=icount)
        log = open(run_dir / LOG_FILE, "w")
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
        fw = QemuFirmware(proc, p, run_dir, argv, log)
        deadline = time.monotonic() + listen_timeout_s
        while time.monotonic() < deadline:
            if _LISTENING in fw.log_text() or _listening(p, proc.pid):
                return fw
            if proc.poll() is not None:
                break
            time.sleep(0.01)
        fw.stop()
        text = fw.log_text()
        if port == 0 and any(t in text for t in _PORT_TAKEN):
            continue                    # another process took the free port first: a new one
        last = text.strip().splitlines()[-1] if text.strip() else "no output"
        what = f"ended ({proc.returncode})" if proc.returncode is not None and proc.returncode >= 0 \
            else f"did not listen within {listen_timeout_s:g} s"
        raise RuntimeError(f"qemu-system-arm -M {get_board(board).machine} {what}: {last}")
    raise RuntimeError("qemu-system-arm: no free port on 127.0.0.1 after 5 attempts")


def connect_uart(port: int, timeout_s: float = 10.0) -> socket.socket:
    """Connect to a board's UART on 127.0.0.1 (``TCP_NODELAY``: each write goes out at once); QEMU then starts
    the guest. Retries until ``timeout_s``; raises ``OSError`` with the last error after it."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            s = socket.create_connection(("127.0.0.1", port), timeout=timeout_s)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            return s
        except OSError:
            if time.monotonic() >= deadline:
                raise
            time.sleep(0.02)
