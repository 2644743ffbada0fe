"""Bus configuration: what a node needs to open its bus (:class:`BusConfig`), resolved from python-can's sources.

Resolution order (as python-can's ``load_config``): explicit arguments > ``can.rc`` >
``CAN_INTERFACE``/``CAN_CHANNEL``/``CAN_CONFIG`` (JSON) with context suffix > the same without >
python-can's config file (``~/can.conf``, ``/etc/can.conf``, ``~/.can``, ``~/.canrc``; section
``[context]`` then ``[default]``). Nothing configured means ``auto``.

``auto``: ``socketcan`` on ``vcan0`` when the kernel supports AF_CAN and ``vcan0`` exists; otherwise a
python-can-remote hub on 127.0.0.1 (:class:`hil_bridge.can.hub.RemoteHub`) started by
:func:`hil_bridge.can.bus.bus_session` and stopped by PID when the session ends. ``virtual`` is for one process.

The bench's theta frames are CAN FD: a socketcan ``vcan0`` needs ``ip link set vcan0 mtu 72`` and the
bus is opened with ``fd=True`` (added automatically for socketcan).
"""

import json
import os
import socket
from dataclasses import dataclass, field

import can
from can.util import load_environment_config, load_file_config

__all__ = ["BusConfig", "socketcan_available", "resolve_config"]


@dataclass(frozen=True)
class BusConfig:
    """What a node process needs to open its own bus.

    Attributes
    ----------
    interface : str
        python-can interface name (``"remote"``, ``"socketcan"``, ``"virtual"``, ...) or ``"auto"``.
    channel : str or int or None
        Channel (``"ws://127.0.0.1:PORT/"``, ``"vcan0"``, a virtual channel name ...).
    options : dict
        Further ``can.Bus`` keyword arguments (``fd``, ``receive_own_messages``, ``bitrate``, ...).
    """

    interface: str
    channel: object = None
    options: dict = field(default_factory=dict)

    def kwargs(self, **overrides):
        """Keyword arguments for ``can.Bus``.

        Parameters
        ----------
        **overrides
            Arguments that win over :attr:`options`.

        Returns
        -------
        dict
        """
        kw = dict(self.options)
        kw.update(overrides)
        kw["interface"] = self.interface
        if self.channel is not None:
            kw["channel"] = self.channel
        return kw

    def open(self, **overrides):
        """Open a ``can.Bus`` with this configuration (``remote``: :class:`hil_bridge.can.remote.FastRemoteBus`).

        Parameters
        ----------
        **overrides
            ``can.Bus`` arguments that win over :attr:`options`.

        Returns
        -------
        can.BusABC

        Raises
        ------
        ValueError
            For ``interface="auto"`` (resolve it with :func:`hil_bridge.can.bus.bus_session` first).
        """
        if self.interface == "auto":
            raise ValueError("interface 'auto' is resolved by bus_session(), not opened directly")
        if self.interface == "remote" and self.channel is not None:
            # the hub's own protocol, with a batched send and a buffered receive (hil_bridge.can.remote)
            from .remote import FastRemoteBus
            kw = self.kwargs(**overrides)
            kw.pop("interface")
            return FastRemoteBus(str(kw.pop("channel")), **kw)
        return can.Bus(**self.kwargs(**overrides))

    def env(self):
        """Environment variables that make a bare ``can.Bus()`` in a child process open this bus."""
        env = {"CAN_INTERFACE": str(self.interface)}
        if self.channel is not None:
            env["CAN_CHANNEL"] = str(self.channel)
        if self.options:
            env["CAN_CONFIG"] = json.dumps(self.options)
        return env

    @classmethod
    def from_env(cls, environ=None):
        """Inverse of :meth:`env` (reads ``CAN_INTERFACE``, ``CAN_CHANNEL``, ``CAN_CONFIG``).

        Parameters
        ----------
        environ : mapping, optional
            Environment (default ``os.environ``).

        Returns
        -------
        BusConfig
        """
        environ = os.environ if environ is None else environ
        options = json.loads(environ.get("CAN_CONFIG", "{}") or "{}")
        iface = options.pop("interface", None)
        chan = options.pop("channel", None)
        return cls(environ.get("CAN_INTERFACE", iface or "auto"), environ.get("CAN_CHANNEL", chan),
                   options)


def socketcan_available(channel="vcan0"):
    """True if the kernel has AF_CAN and the network interface ``channel`` exists.

    Parameters
    ----------
    channel : str, optional
        SocketCAN interface name.

    Returns
    -------
    bool
    """
    af_can = getattr(socket, "AF_CAN", None)
    if af_can is None:
        return False
    try:
        s = socket.socket(af_can, socket.SOCK_RAW, socket.CAN_RAW)
    except OSError:  # errno 97 EAFNOSUPPORT on kernels without SocketCAN
        return False
    try:
        return os.path.exists(f"/sys/class/net/{channel}")
    finally:
        s.close()


def resolve_config(interface=None, channel=None, *, context=None, config_path=None, **options):
    """Merge explicit arguments with python-can's configuration sources.

    Parameters
    ----------
    interface : str, optional
        Interface name or ``"auto"``; None reads the configuration (default ``"auto"``).
    channel : str or int, optional
        Channel; None reads the configuration.
    context : str, optional
        python-can config context (``CAN_INTERFACE_<CONTEXT>``, file section ``[<context>]``).
    config_path : str, optional
        Explicit python-can config file.
    **options
        Further ``can.Bus`` arguments.

    Returns
    -------
    BusConfig
        May still say ``"auto"`` (see :func:`hil_bridge.can.bus.bus_session`).
    """
    given = dict(options)
    if interface is not None:
        given["interface"] = interface
    if channel is not None:
        given["channel"] = channel
    merged = {}
    sources = [given, dict(can.rc), load_environment_config(context) if context else {},
               load_environment_config(), load_file_config(config_path, context) if context else {},
               load_file_config(config_path)]
    for src in sources:
        src = dict(src)
        if "bustype" in src:
            src.setdefault("interface", src.pop("bustype"))
            src.pop("bustype", None)
        for k, v in src.items():
            if k not in merged and v is not None:
                merged[k] = can.util.cast_from_string(v) if isinstance(v, str) else v
    iface = merged.pop("interface", None) or "auto"
    chan = merged.pop("channel", None)
    if iface == "socketcan":
        merged.setdefault("fd", True)
    return BusConfig(str(iface), chan, merged)
