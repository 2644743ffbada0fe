"""The bench talks on loopback only: pymavlink's ``udpout`` sockets are pinned to 127.0.0.1 (the kernel would
bind them to 0.0.0.0 on the first send and accept datagrams from any host), and every MAVLink URL the CLI takes
names a loopback host."""
import os
import subprocess
import sys

import pytest

from hil_bridge import cli
from hil_bridge.links.mavlink_link import MavlinkHilLink
from hil_bridge.mavlink.loopback import is_loopback_host, pin_to_loopback
from pymavlink import mavutil

from test_mavlink_helpers import Bench


def test_vehicle_endpoint_receives_on_loopback_only():
    b = Bench()
    try:
        host, port = b.ep.conn.port.getsockname()
        assert host == "127.0.0.1" and port > 0
    finally:
        b.close()


def test_hil_link_sockets_on_loopback_only():
    link = MavlinkHilLink(ts_s=0.1)
    try:
        for end in (link.plant, link.fw):
            assert end.conn.port.getsockname()[0] == "127.0.0.1"
    finally:
        link.close()


def test_pin_to_loopback_refuses_another_host_and_leaves_udpin_alone():
    out = mavutil.mavlink_connection("udpout:192.0.2.1:14550", source_system=1)
    try:
        with pytest.raises(ValueError, match="not loopback"):
            pin_to_loopback(out)
    finally:
        out.close()
    inp = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1)
    try:
        before = inp.port.getsockname()
        pin_to_loopback(inp)
        assert inp.port.getsockname() == before
    finally:
        inp.close()


@pytest.mark.parametrize("host, ok", [("127.0.0.1", True), ("127.3.4.5", True), ("localhost", True), ("::1", True),
                                      ("127.example.com", False), ("0.0.0.0", False), ("10.0.0.1", False),
                                      ("", False)])
def test_is_loopback_host(host, ok):
    assert is_loopback_host(host) is ok


@pytest.mark.parametrize("argv", [["gcs", "--connect", "udpout:10.0.0.1:14550", "--params"],
                                  ["gcs", "--connect", "udpin:127.example.com:14550", "--params"],
                                  ["mission", "waypoints", "--mavlink", "udpout:192.0.2.7:14550"]])
def test_cli_refuses_a_mavlink_url_off_loopback(argv, capsys):
    rc = cli.main(argv)
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith("hopfield-auv: error:") and "loopback" in err, err
