"""Bus factory, automatic transport choice and hub lifecycle (hub and peer in separate processes)."""
import os
import socket
import struct
import subprocess
import sys
import time

import can
import numpy as np
import pytest

from hil_bridge.can.bench import (COUNT_ID, READY_ID, STOP_ID, start_echo_process, stop_process,
                                  wait_ready)
from hil_bridge.can.bus import BusConfig, bus_session, resolve_config, socketcan_available
from hil_bridge.can.codec import Reason, Transmitter, firmware_receiver
from hil_bridge.can.hub import RemoteHub, free_port, port_is_free


@pytest.fixture
def clean_can_env(monkeypatch, tmp_path):
    for k in list(os.environ):
        if k.startswith("CAN_"):
            monkeypatch.delenv(k)
    empty = tmp_path / "can.conf"
    empty.write_text("")
    return str(empty)


def _pid_alive(pid):
    # not our child (re-parented): read the state from /proc; zombies count as dead
    try:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state not in ("Z", "X")


def _kernel_has_af_can():
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
        return True
    except (OSError, AttributeError):
        return False


def test_socketcan_detection_matches_kernel():
    expected = _kernel_has_af_can() and os.path.exists("/sys/class/net/vcan0")
    assert socketcan_available("vcan0") == expected
    assert socketcan_available("no-such-if0") is False


def test_resolve_explicit_env_and_file(monkeypatch, clean_can_env, tmp_path):
    assert resolve_config(config_path=clean_can_env).interface == "auto"
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "env-chan")
    monkeypatch.setenv("CAN_CONFIG", '{"receive_own_messages": true}')
    cfg = resolve_config(config_path=clean_can_env)
    assert cfg == BusConfig("virtual", "env-chan", {"receive_own_messages": True})
    # explicit arguments win over the environment
    cfg = resolve_config("virtual", "explicit", config_path=clean_can_env)
    assert cfg.channel == "explicit" and cfg.options == {"receive_own_messages": True}
    for k in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG"):
        monkeypatch.delenv(k)
    conf = tmp_path / "bench.conf"
    conf.write_text("[default]\ninterface = virtual\nchannel = file-chan\n"
                    "[plant]\nchannel = plant-chan\n")
    assert resolve_config(config_path=str(conf)).channel == "file-chan"
    assert resolve_config(config_path=str(conf), context="plant").channel == "plant-chan"
    # socketcan gets fd=True for the CAN FD theta frames
    assert resolve_config("socketcan", "vcan0", config_path=clean_can_env).options["fd"] is True


def test_env_round_trip_opens_same_bus():
    cfg = BusConfig("virtual", "env-rt", {"receive_own_messages": False})
    assert BusConfig.from_env(cfg.env()) == cfg
    with cfg.open() as a, BusConfig.from_env(cfg.env()).open() as b:
        a.send(can.Message(arbitration_id=0x100, is_extended_id=False, data=b"\x01"))
        assert b.recv(1.0).data == b"\x01"


@pytest.mark.process
def test_auto_without_socketcan_starts_hub_and_two_processes_exchange(clean_can_env):
    if socketcan_available():
        pytest.skip("machine has vcan0: auto picks socketcan")
    with bus_session("auto", config_path=clean_can_env, hub_timeout_s=10.0) as cfg:
        assert cfg.interface == "remote" and cfg.channel.startswith("ws://127.0.0.1:")
        port = int(cfg.channel.rsplit(":", 1)[1].strip("/"))
        assert not port_is_free(port)
        with cfg.open() as bus:
            proc = start_echo_process(cfg, max_seconds=30.0)
            try:
                assert wait_ready(bus, timeout_s=20.0)
                tx = Transmitter("sensor")
                rx = firmware_receiver()
                for k in range(50):
                    y = np.full(14, 0.01 * k)
                    rx.expect(k)
                    for m in tx.encode(y, k):
                        bus.send(m)
                    n = 0
                    while n < len(tx):  # the other process echoes every frame
                        r = bus.recv(2.0)
                        assert r is not None, "echo timed out"
                        if r.arbitration_id == READY_ID:
                            continue
                        assert rx.feed(r) == Reason.ACCEPTED
                        n += 1
                    assert rx.complete("sensor", k)
                    np.testing.assert_allclose(rx.values["sensor"], y, atol=1e-9)
                # FD frames and the stop handshake
                bus.send(can.Message(arbitration_id=STOP_ID, is_extended_id=False, data=b""))
                t_end = time.monotonic() + 10
                count = None
                while count is None and time.monotonic() < t_end:
                    r = bus.recv(1.0)
                    if r is not None and r.arbitration_id == COUNT_ID:
                        count = struct.unpack("<I", bytes(r.data))[0]
                assert count == 50 * len(tx)
            finally:
                assert stop_process(proc, timeout_s=10.0) == 0
    # session over: hub stopped by PID, port released
    assert port_is_free(port)


@pytest.mark.process
def test_hub_lifecycle_pid_and_port(tmp_path):
    hub = RemoteHub(start_timeout_s=10.0, log_path=tmp_path / "hub.log")
    with hub:
        pid, port = hub.pid, hub.port
        assert hub.running() and hub.url == f"ws://127.0.0.1:{port}/"
        os.kill(pid, 0)  # alive
        with hub.bus_config().open() as a, hub.bus_config().open() as b:
            fd = can.Message(arbitration_id=0x210, is_extended_id=False, is_fd=True,
                             data=bytes(range(20)))
            time.sleep(0.05)
            a.send(fd)
            r = b.recv(2.0)
            assert r is not None and r.is_fd and bytes(r.data) == bytes(range(20))
    assert not hub.running() and hub.pid is None
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    assert port_is_free(port)
    assert hub.stop() is None  # idempotent


@pytest.mark.process
def test_hub_refuses_non_loopback_and_bounds_its_lifetime():
    with pytest.raises(ValueError):
        RemoteHub(host="0.0.0.0")
    hub = RemoteHub(max_lifetime_s=1.0).start()
    try:
        proc = hub.process
        assert proc.wait(10.0) == 3  # exits by itself after its lifetime
    finally:
        hub.stop()


@pytest.mark.process
def test_hub_exits_when_parent_dies(tmp_path):
    port = free_port()
    code = ("import sys, time; sys.path.insert(0, %r)\n"
            "from hil_bridge.can.hub import RemoteHub\n"
            "h = RemoteHub(port=%d).start(); print(h.pid, flush=True); time.sleep(60)\n"
            % (os.getcwd(), port))
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        hub_pid = int(parent.stdout.readline())
    finally:
        parent.kill()
        parent.wait(10)
    assert _pid_alive(hub_pid) or port_is_free(port)
    t_end = time.monotonic() + 10
    while time.monotonic() < t_end and _pid_alive(hub_pid):
        time.sleep(0.1)
    assert port_is_free(port)
    assert not _pid_alive(hub_pid)
