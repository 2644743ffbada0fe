"""Candump ``.log`` recording of bench traffic, flushed once per tick.

Lines are python-can's ``CanutilsLogWriter`` format (``(1700000000.123456) can0 100#00112233...`` with a
trailing ``R``/``T`` for received/sent; CAN FD as ``ID##<flags><data>``), which ``can.LogReader``,
can-utils' ``log2asc`` and ``python -m cantools decode hil_bridge/can/auv_hil.dbc < file.log`` read.
:meth:`CandumpLog.flush` (call it at the end of every tick) pushes buffered lines to the OS, so the file
is complete up to the last tick even if the process crashes.
"""

import os
import time

import can

__all__ = ["CandumpLog", "LoggingBus"]


class CandumpLog:
    """Write frames to a candump ``.log`` file.

    Parameters
    ----------
    path : str or pathlib.Path
        Output file (``.log``); truncated unless ``append``.
    channel : str, optional
        Channel name written for frames whose ``channel`` is None.
    append : bool, optional
        Append to an existing file.
    """

    def __init__(self, path, channel="can0", append=False):
        self.path = os.fspath(path)
        self.writer = can.CanutilsLogWriter(self.path, channel=channel, append=append)
        self.frames = 0

    def write(self, msg, timestamp=None, is_rx=None):
        """Log one frame.

        Parameters
        ----------
        msg : can.Message
            Frame (not kept; the message is restored unchanged).
        timestamp : float, optional
            Epoch seconds to write instead of ``msg.timestamp`` (e.g. send time of a new frame).
        is_rx : bool, optional
            Direction mark to write instead of ``msg.is_rx``.
        """
        old_ts, old_rx = msg.timestamp, msg.is_rx
        if timestamp is not None:
            msg.timestamp = timestamp
        if is_rx is not None:
            msg.is_rx = is_rx
        try:
            self.writer.on_message_received(msg)
        finally:
            msg.timestamp, msg.is_rx = old_ts, old_rx
        self.frames += 1

    def flush(self, fsync=False):
        """Hand buffered lines to the OS (and to the disk if ``fsync``)."""
        f = self.writer.file
        f.flush()
        if fsync:
            os.fsync(f.fileno())

    def close(self):
        """Flush and close the file."""
        if self.writer is not None:
            self.writer.stop()
            self.writer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class LoggingBus:
    """A bus wrapper that logs every frame sent and received (``T``/``R``) into a :class:`CandumpLog`.

    Parameters
    ----------
    bus : can.BusABC
        Open bus (not closed by this wrapper unless :meth:`shutdown` is called).
    log : CandumpLog
        Destination.
    clock : callable, optional
        Epoch-seconds clock for sent frames (default ``time.time``).
    """

    def __init__(self, bus, log, clock=time.time):
        self.bus = bus
        self.log = log
        self.clock = clock

    def send(self, msg, timeout=None):
        """Send ``msg`` and log it as transmitted."""
        self.bus.send(msg, timeout=timeout)
        self.log.write(msg, timestamp=self.clock(), is_rx=False)

    def recv(self, timeout=None):
        """Receive one frame (or None) and log it as received."""
        msg = self.bus.recv(timeout)
        if msg is not None:
            self.log.write(msg, is_rx=True)
        return msg

    def end_tick(self):
        """Flush the log (call once per tick)."""
        self.log.flush()

    def shutdown(self):
        """Flush the log and shut the wrapped bus down."""
        self.log.flush()
        self.bus.shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.shutdown()
        return False
