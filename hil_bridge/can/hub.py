"""Lifecycle of the python-can-remote hub on loopback (the CAN "wire" where SocketCAN is missing).

The hub is ``python -m can_remote --interface virtual --channel 0 -H 127.0.0.1 -p PORT`` (package
python-can-remote): one ``virtual`` bus per websocket client on one channel, so every client receives the
frames of every other client. :class:`RemoteHub` picks a free port, starts the hub, waits (bounded) until it
accepts TCP connections, and stops it by PID (SIGTERM, then SIGKILL) on ``stop``, on context exit and at
interpreter exit. The hub also exits by itself when its parent dies or after ``max_lifetime_s``.
Nodes open their bus with ``interface="remote", channel="ws://127.0.0.1:PORT/"``
(:meth:`RemoteHub.bus_config`).
"""

import atexit
import ipaddress
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

from .config import BusConfig

__all__ = ["RemoteHub", "free_port", "wait_for_port", "port_is_free", "stop_process"]

_LAUNCHER = Path(__file__).with_name("_hub_main.py")


def _check_loopback(host):
    if not ipaddress.ip_address(socket.gethostbyname(host)).is_loopback:
        raise ValueError(f"hub host {host!r} is not a loopback address")


def free_port(host="127.0.0.1"):
    """A TCP port that is free on ``host`` right now (the OS picks it).

    Parameters
    ----------
    host : str, optional
        Loopback address.

    Returns
    -------
    int
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def port_is_free(port, host="127.0.0.1"):
    """True if nothing listens on ``host:port`` and a new server could bind it.

    The bind uses ``SO_REUSEADDR`` (as servers do), so connections of the stopped hub lingering in
    TIME_WAIT do not count as "in use".

    Parameters
    ----------
    port : int
        TCP port.
    host : str, optional
        Loopback address.

    Returns
    -------
    bool
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.5)
        if s.connect_ex((host, port)) == 0:
            return False
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
            s.listen(1)
        except OSError:
            return False
        return True


def wait_for_port(port, host="127.0.0.1", timeout_s=10.0, process=None):
    """Wait until ``host:port`` accepts a TCP connection.

    Parameters
    ----------
    port : int
        TCP port.
    host : str, optional
        Address.
    timeout_s : float, optional
        Upper bound on the wait.
    process : subprocess.Popen, optional
        Give up early if this process exits.

    Returns
    -------
    bool
        True once a connection succeeded, False on timeout or process exit.
    """
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if process is not None and process.poll() is not None:
            return False
        try:
            with socket.create_connection((host, port), timeout=0.2):
                return True
        except OSError:
            time.sleep(0.02)
    return False


def stop_process(proc, timeout_s: float = 3.0):
    """Stop a child by PID: SIGTERM, then SIGKILL after ``timeout_s``; returns its exit status (None: no child)."""
    if proc is None:
        return None
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout_s)
    return proc.returncode


class RemoteHub:
    """A python-can-remote hub process on loopback.

    Parameters
    ----------
    host : str, optional
        Loopback address to bind (anything else is refused).
    port : int or None, optional
        TCP port; None picks a free one (retried up to 3 times if another process grabs it).
    start_timeout_s : float, optional
        Bound on the wait for the hub to accept connections.
    max_lifetime_s : float, optional
        The hub exits by itself after this many seconds (0: only when the parent dies or on stop).
    log_path : str or pathlib.Path or None, optional
        File for the hub's stdout/stderr (default: discarded).

    Examples
    --------
    >>> with RemoteHub() as hub:                     # doctest: +SKIP
    ...     bus = hub.bus_config().open()
    """

    def __init__(self, host="127.0.0.1", port=None, start_timeout_s=10.0, max_lifetime_s=3600.0,
                 log_path=None):
        _check_loopback(host)
        self.host = host
        self.port = port
        self.start_timeout_s = float(start_timeout_s)
        self.max_lifetime_s = float(max_lifetime_s)
        self.log_path = log_path
        self.process = None
        self.start_time_s = None

    @property
    def pid(self):
        """PID of the hub process (None when not running)."""
        return None if self.process is None else self.process.pid

    @property
    def url(self):
        """Websocket URL the ``remote`` interface connects to."""
        return f"ws://{self.host}:{self.port}/"

    def bus_config(self, **options):
        """:class:`BusConfig` a node uses to open its bus on this hub.

        Parameters
        ----------
        **options
            Further ``can.Bus`` arguments (e.g. ``receive_own_messages``).

        Returns
        -------
        BusConfig
        """
        return BusConfig("remote", self.url, options)

    def running(self):
        """True while the hub process lives."""
        return self.process is not None and self.process.poll() is None

    def start(self):
        """Start the hub and wait until it accepts connections.

        Returns
        -------
        RemoteHub
            self.

        Raises
        ------
        RuntimeError
            If the hub does not accept connections within ``start_timeout_s`` (it is stopped).
        """
        if self.running():
            return self
        fixed = self.port is not None
        attempts = 1 if fixed else 3
        t0 = time.monotonic()
        for _ in range(attempts):
            if not fixed:
                self.port = free_port(self.host)
            cmd = [sys.executable, str(_LAUNCHER), str(os.getpid()), repr(self.max_lifetime_s), "--",
                   "--interface", "virtual", "--channel", "0", "--fd",
                   "-H", self.host, "-p", str(self.port)]
            out = open(self.log_path, "ab") if self.log_path else subprocess.DEVNULL
            try:
                self.process = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=out,
                                                stderr=subprocess.STDOUT, close_fds=True)
            finally:
                if out is not subprocess.DEVNULL:
                    out.close()
            atexit.register(self.stop)
            remaining = max(0.5, self.start_timeout_s - (time.monotonic() - t0))
            if wait_for_port(self.port, self.host, remaining, self.process):
                self.start_time_s = time.monotonic() - t0
                return self
            self.stop()
        raise RuntimeError(f"python-can-remote hub did not start on {self.host}:{self.port} "
                           f"within {self.start_timeout_s} s")

    def stop(self, timeout_s=5.0):
        """Stop the hub by PID (SIGTERM, then SIGKILL after ``timeout_s``).

        Parameters
        ----------
        timeout_s : float, optional
            Wait after each signal.

        Returns
        -------
        int or None
            Exit code of the hub (None if it was not started).
        """
        proc = self.process
        if proc is None:
            return None
        atexit.unregister(self.stop)
        self.process = None
        return stop_process(proc, timeout_s)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False

    def __repr__(self):
        state = f"pid {self.pid}" if self.running() else "stopped"
        return f"RemoteHub({self.url}, {state})"
