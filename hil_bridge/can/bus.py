"""Bus sessions: the configured transport, or a hub started for the run (:func:`bus_session`).

The configuration itself (:class:`BusConfig`, :func:`resolve_config`, :func:`socketcan_available`, the ``auto``
rules) is :mod:`hil_bridge.can.config`, re-exported here; a hub (:mod:`hil_bridge.can.hub`) needs only that.
"""
from __future__ import annotations

import contextlib

from .config import BusConfig, resolve_config, socketcan_available
from .hub import RemoteHub

__all__ = ["BusConfig", "socketcan_available", "resolve_config", "bus_session"]


@contextlib.contextmanager
def bus_session(interface=None, channel=None, *, context=None, hub_port=None, hub_timeout_s=10.0,
                hub_max_lifetime_s=3600.0, hub_log_path=None, **options):
    """Resolve the configuration and keep the transport alive for the bench run.

    Parameters
    ----------
    interface, channel, context, options
        As :func:`resolve_config`.
    hub_port : int, optional
        Port for a hub started by ``auto`` (default: a free one).
    hub_timeout_s : float, optional
        Bound on the hub start.
    hub_max_lifetime_s : float, optional
        The hub exits by itself after this long.
    hub_log_path : str, optional
        Hub output file.

    Yields
    ------
    BusConfig
        A concrete configuration (``socketcan``/``vcan0``, ``remote`` to the started hub, or what was
        configured); pass it, or its :meth:`BusConfig.env`, to the node processes.
    """
    cfg = resolve_config(interface, channel, context=context, **options)
    if cfg.interface != "auto":
        yield cfg
        return
    vcan = cfg.channel if isinstance(cfg.channel, str) and not cfg.channel.startswith("ws") \
        else "vcan0"
    if socketcan_available(vcan):
        opts = dict(cfg.options)
        opts.setdefault("fd", True)
        yield BusConfig("socketcan", vcan, opts)
        return
    with RemoteHub(port=hub_port, start_timeout_s=hub_timeout_s, max_lifetime_s=hub_max_lifetime_s,
                   log_path=hub_log_path) as hub:
        yield hub.bus_config(**cfg.options)
