"""Keep pymavlink's UDP sockets on loopback.

pymavlink's ``udpout:`` connection never binds its socket, so the kernel binds it to the wildcard address
(0.0.0.0) on the first ``sendto`` and the connection then receives datagrams from any host. The bench binds
only 127.0.0.1: :func:`pin_to_loopback` binds such a socket to 127.0.0.1 (an ephemeral port) before anything
is sent.
"""
from __future__ import annotations

import ipaddress

__all__ = ["pin_to_loopback", "is_loopback_host"]


def is_loopback_host(host: str) -> bool:
    """True for ``localhost`` and IPv4/IPv6 loopback literals (``127.0.0.0/8``, ``::1``); no name lookup."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def pin_to_loopback(conn) -> None:
    """Bind an unbound ``udpout`` socket of a pymavlink connection to 127.0.0.1 (other connections unchanged).

    Raises
    ------
    ValueError
        The connection sends to a host that is not loopback.
    """
    from pymavlink import mavutil

    if not isinstance(conn, mavutil.mavudp) or conn.udp_server:
        return
    host = conn.destination_addr[0]
    if not is_loopback_host(host):
        raise ValueError(f"MAVLink destination {host} is not loopback (the bench talks on 127.0.0.1 only)")
    conn.port.bind(("127.0.0.1", 0))
