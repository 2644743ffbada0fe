"""The host build of the whole C firmware as one executable, and the process the plant talks to.

:func:`build_host` compiles :file:`firmware_py/c/main.c`, :file:`fw_node.c`, :file:`hil_bridge/pil/c/platform_host.c`, the
firmware API and the run's C image with gcc into a cache (``$HOPFIELD_AUV_CACHE/pil``, keyed by the hash of
every source, the image, the flags and the compiler, renamed into place atomically, as
:mod:`firmware_py.targets.c_build` does). :func:`start_host` starts it: it listens on 127.0.0.1 (a free port) and
waits for the plant's :class:`~hil_bridge.links.serial_bus.SerialFrameBus`, like QEMU with the board's UART on a
``-chardev socket``. :class:`FirmwareProcess` (pid, port, poll, wait, stop, report lines) is what the orchestrator
holds, for the host build here and for QEMU (:mod:`hil_bridge.pil.qemu`, slice F).

The image is the run's standalone C image (:func:`firmware_py.design.fw_image.firmware_image` of the firmware
state :func:`hil_bridge.nodes.common.build_firmware` makes, as the Python firmware node of the run starts from);
the API is :file:`firmware_py/c/fw.h`.
"""
from __future__ import annotations

import hashlib
import os
import pathlib
import re
import shutil
import signal
import subprocess
import tempfile
import time

__all__ = ["C_DIR", "HOST_CFLAGS", "HostBuildError", "FirmwareProcess", "build_host", "start_host", "node_defines",
           "REPORT_FILE", "parse_report"]

C_DIR = pathlib.Path(__file__).resolve().parents[2] / "firmware_py" / "c"
#: the firmware's bench lines (plat_report: stderr of the host build, semihosting of the MCU) in the run directory
REPORT_FILE = "firmware_report.txt"
#: gcc flags of the host build (no FMA: the same bits as the MCU; never -ffast-math)
HOST_CFLAGS = ("-O2", "-std=c99", "-ffp-contract=off", "-fno-fast-math", "-Wall")
_NODE_SOURCES = ("main.c", "fw_node.c")
#: the host's board hooks (bench code beside this module: a POSIX process standing in for the MCU)
HOST_BOARD_SOURCE = pathlib.Path(__file__).resolve().parent / "c" / "platform_host.c"
_HEADERS = ("platform.h", "fw_text.h", "fw_node.h", "dbc_frames.h", "layout.h", "fw.h", "vehicle.h", "fw_math.h",
            "channel_f32.h", "channel_fx.h", "fw_fx.h", "guidance_fx.h")


class HostBuildError(ValueError):
    """The host build failed (no gcc, compile error): one line."""


def node_defines(cfg) -> dict:
    """The node's compile-time settings of a run: planned ticks, status/theta cadence (DBC cycle times in ticks
    of Ts), the plant-lost bound (ms)."""
    from hil_bridge.can.c_frames import FRAME_SET
    from hil_bridge.links.can_link import cycle_ticks

    return {"FW_TICKS_PLANNED": int(cfg.ticks), "FW_STATUS_EVERY": cycle_ticks("status", cfg.ts, FRAME_SET),
            "FW_THETA_EVERY": cycle_ticks("theta", cfg.ts, FRAME_SET),
            "FW_PLANT_LOST_MS": int(round(1000 * float(getattr(cfg, "plant_lost_s", 3.0))))}


def _cache_dir() -> pathlib.Path:
    from firmware_py.targets.c_build import _cache_dir as base
    return base() / "pil"


def build_host(cfg, *, image_sources=None) -> pathlib.Path:
    """Compile (or find in the cache) the host executable of the run ``cfg`` (a NodeConfig or MissionConfig).

    Parameters
    ----------
    cfg : hil_bridge.nodes.common.NodeConfig
        The run: target (a C-shell target), mission, Ts, ticks, parameters.
    image_sources : (str, str), optional
        ``(fw_image.h, fw_image.c)``; default: the image of the firmware :func:`build_firmware` builds.

    Returns
    -------
    pathlib.Path
        The executable.

    Raises
    ------
    HostBuildError
        No gcc, or the build failed.
    """
    if image_sources is None:
        from firmware_py.design.fw_image import firmware_image
        from hil_bridge.nodes.common import NodeConfig, build_firmware
        ncfg = cfg if isinstance(cfg, NodeConfig) else NodeConfig(cfg)
        if not ncfg.target.c_shell:
            raise HostBuildError(f"--link pil runs the C firmware: --target {ncfg.target} has no C build")
        _, _, fw = build_firmware(ncfg)
        im = firmware_image(fw)
        image_sources = (im.header, im.source)
    cc = os.environ.get("CC", "gcc")
    exe = shutil.which(cc)
    if exe is None:
        raise HostBuildError(f"the host build of the firmware needs a C compiler: {cc!r} not found on PATH "
                             "(install gcc, or set CC)")
    from firmware_py.targets.fw_host import BUILD_DEFINES, BUILD_SOURCES
    m = re.search(r"^#define FW_IMAGE_BUILD_(F32|FX32) 1", image_sources[0], re.M)
    if m is None:
        raise HostBuildError("the firmware image names no build (FW_IMAGE_BUILD_F32 | FW_IMAGE_BUILD_FX32)")
    # the standalone firmware of the image's build only (the f32 build then holds no double code)
    fw_sources = BUILD_SOURCES[m[1]]
    defines = [BUILD_DEFINES[m[1]]] + [f"-D{k}={v}" for k, v in sorted(node_defines(cfg).items())]
    h = hashlib.sha256()
    for name in _NODE_SOURCES + fw_sources + _HEADERS:
        h.update(name.encode())
        h.update((C_DIR / name).read_bytes())
    h.update(HOST_BOARD_SOURCE.read_bytes())
    for text in image_sources:
        h.update(text.encode())
    h.update(" ".join(HOST_CFLAGS + tuple(defines)).encode())
    h.update(cc.encode())
    key = h.hexdigest()[:20]
    out_dir = _cache_dir()
    path = out_dir / f"fw_host_{key}"
    if path.exists():
        return path
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="fw_host_", dir=out_dir) as tmp:
        tmpd = pathlib.Path(tmp)
        (tmpd / "fw_image.h").write_text(image_sources[0])
        (tmpd / "fw_image.c").write_text(image_sources[1])
        out = tmpd / "fw_host"
        cmd = [exe, *HOST_CFLAGS, *defines, "-I", str(tmpd), "-I", str(C_DIR), "-o", str(out),
               *[str(C_DIR / s) for s in _NODE_SOURCES + fw_sources], str(HOST_BOARD_SOURCE), str(tmpd / "fw_image.c"),
               "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        if r.returncode != 0:
            first = next((ln for ln in r.stderr.splitlines() if "error" in ln), r.stderr.strip()[:300])
            raise HostBuildError(f"{cc} failed ({r.returncode}) building the host firmware: {first}")
        os.replace(out, path)
    return path


def parse_report(lines) -> dict:
    """The firmware's ``fw-*`` report lines as dicts: ``{"fw-budget": {...}, "fw-rx": {...}, "fw-end": {...}}``
    (integers where the value is one; ``reason`` keeps the rest of its line)."""
    out = {}
    for line in lines:
        head, _, rest = line.strip().partition(" ")
        if not head.startswith("fw-"):
            continue
        d = {}
        if "reason=" in rest:
            rest, _, reason = rest.partition("reason=")
            d["reason"] = reason.strip()
        for item in rest.split():
            k, _, v = item.partition("=")
            try:
                d[k] = int(v, 0)
            except ValueError:
                d[k] = v
        out[head] = d
    return out


class FirmwareProcess:
    """A running firmware (host executable or QEMU) whose serial line listens on 127.0.0.1:``port``.

    Attributes
    ----------
    pid : int
    port : int
    report_path : pathlib.Path
        Its bench lines (plat_report), kept in the run directory.
    """

    def __init__(self, proc: subprocess.Popen, port: int, report_path, report_fh=None):
        self._proc = proc
        self.pid = proc.pid
        self.port = int(port)
        self.report_path = pathlib.Path(report_path)
        self._fh = report_fh

    def poll(self):
        """Exit status if it ended, else None."""
        return self._proc.poll()

    def wait(self, timeout_s: float):
        """Wait up to ``timeout_s``; the exit status, or None if it still runs."""
        try:
            return self._proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def stop(self) -> None:
        """SIGTERM, then SIGKILL by PID, bounded (<= 5 s in all); idempotent."""
        if self._proc.poll() is None:
            try:
                os.kill(self.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            if self.wait(2.0) is None:
                try:
                    os.kill(self.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.wait(2.5)
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def report_lines(self) -> list:
        """The lines of plat_report so far."""
        try:
            return self.report_path.read_text(encoding="utf-8", errors="replace").splitlines()
        except OSError:
            return []


def start_host(exe, run_dir, *, port: int = 0, listen_timeout_s: float = 10.0) -> FirmwareProcess:
    """Start the host executable; it listens on 127.0.0.1 (``port``, 0: a free one) for the plant.

    Parameters
    ----------
    exe : str or pathlib.Path
        From :func:`build_host`.
    run_dir : str or pathlib.Path
        Run directory: its bench lines go to ``firmware_report.txt`` there.
    port : int, optional
        TCP port (0: the OS picks a free one; the process says which in its first line).
    listen_timeout_s : float, optional
        Bound on the wait for that line.

    Returns
    -------
    FirmwareProcess

    Raises
    ------
    RuntimeError
        It did not start listening within the bound (it is stopped first).
    """
    run_dir = pathlib.Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    report = run_dir / REPORT_FILE
    fh = open(report, "wb")
    env = dict(os.environ, FW_PORT=str(int(port)))
    proc = subprocess.Popen([str(exe)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=fh, env=env,
                            close_fds=True)
    fp = FirmwareProcess(proc, 0, report, fh)
    t_end = time.monotonic() + listen_timeout_s
    while time.monotonic() < t_end:
        for line in fp.report_lines():
            if line.startswith("fw-listen port="):
                fp.port = int(line.split("=", 1)[1])
                return fp
        if proc.poll() is not None:
            break
        time.sleep(0.02)
    fp.stop()
    last = (fp.report_lines() or ["no output"])[-1]
    raise RuntimeError(f"the host firmware did not listen on 127.0.0.1 within {listen_timeout_s:g} s: {last}")
