"""A rogue third node on a real hub during a lockstep mission (the adversarial tester's failure, issue #12).

The rogue is a third python-can-remote client on the hub (127.0.0.1, a free port). It knows the DBC (IDs, data
IDs: valid CRCs) and reads alive counters, ticks and the session off the wire. Without ``--can-auth`` it feeds
depth 999 ft and x/y + 300 ft in frames with valid CRCs and fitting alive counters (for the tick it just saw,
and ahead of the plant for the next one), and one forged HIL_SYNC stop; on main those values were used and
the stop ended the firmware. With ``--can-auth`` it replays and tampers with what it sees (CRC fixed up) and
forges a stop: nothing of it is used and the mission is the in-process mission bit for bit.
"""
import json
import os
import threading
import time

import can
import numpy as np
import pytest

from hil_bridge.can.codec import Receiver, Transmitter, frame_layouts
from hil_bridge.can.e2e import e2e_crc
from hil_bridge.can.hub import RemoteHub
from hil_bridge.nodes.common import read_csv
from hil_bridge.nodes.orchestrator import load_run, run_mission_can

pytestmark = pytest.mark.process

DURATION_S = 20.0
N_TICKS = 201
STOP_AT_TICK = 30
STOP2_AT_TICK = 60                  # a second forged stop, with the plant's session copied off the wire
IDS_FD = {"sync": 128, "motion": 272, "pose": 273, "act": 520, "state": 784}
IDS_AUTH = {"sync": 144, "motion": 288, "pose": 289, "act": 536, "state": 800}
FW_RX_AUTH = (144, 288, 289)


@pytest.fixture(autouse=True)
def _clean_can_env(monkeypatch):
    for key in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG"):
        monkeypatch.delenv(key, raising=False)


class Rogue(threading.Thread):
    """The third node. ``mode``: ``sensors`` (absurd sensor frames + one forged stop), ``actuators`` (absurd
    actuator frames), ``auth`` (replays, tampered copies with fixed CRCs and a forged stop on the secoc frames)."""

    def __init__(self, bus, mode):
        super().__init__(daemon=True)
        self.bus, self.mode = bus, mode
        self.halt = threading.Event()
        self.sent = {}                    # frame id -> frames sent
        self.sync_rx = Receiver(["sync"], frames="fd")      # learns the full tick of the genuine HIL_SYNC
        self.tx_sens = Transmitter("sensor", frames="fd")
        self.tx_act = Transmitter("actuator", frames="fd")
        self.tx_sync = Transmitter("sync", frames="fd")     # its own session: it cannot know the plant's ahead
        self.stop_sent = self.stop2_sent = False
        self.error = None

    def _send(self, fid, data, is_fd=True):
        self.bus.send(can.Message(arbitration_id=fid, data=bytes(data), is_extended_id=False, is_fd=is_fd,
                                  check=False))
        self.sent[fid] = self.sent.get(fid, 0) + 1

    def run(self):
        try:
            tick = None
            while not self.halt.is_set():
                m = self.bus.recv(0.05)
                if m is None:
                    continue
                fid, d = m.arbitration_id, bytes(m.data)
                alive = (d[1] & 0x0F) if d else 0
                if self.mode == "auth":
                    self._auth(fid, d)
                    continue
                if fid == IDS_FD["sync"]:
                    if self.sync_rx.feed(m) == 0:
                        tick = int(self.sync_rx.values["sync"][0])
                        if self.mode == "sensors" and tick >= STOP_AT_TICK and not self.stop_sent:
                            self.tx_sync.alive[0] = (alive + 1) & 15       # in sequence, one tick ahead
                            (s,) = self.tx_sync.encode([tick + 1, 0, 0], tick + 1)
                            self._send(s.arbitration_id, s.data, s.is_fd)
                            self.stop_sent = True
                        elif (self.mode == "sensors" and tick >= STOP2_AT_TICK and not self.stop2_sent
                              and getattr(self.sync_rx, "session", None) is not None):
                            copy = Transmitter("sync", frames="fd", session=self.sync_rx.session)
                            copy.alive[0] = (alive + 1) & 15
                            (s,) = copy.encode([tick + 1, 0, 0], tick + 1)
                            self._send(s.arbitration_id, s.data, s.is_fd)
                            self.stop2_sent = True
                elif self.mode == "sensors" and fid == IDS_FD["pose"] and tick is not None:
                    v = np.zeros(14)
                    v[0], v[6], v[7], v[8] = 5.0, 300.0, 300.0, 999.0        # x, y +300 ft, depth 999 ft
                    for k, a in ((tick, alive), (tick + 1, alive + 1)):     # this tick (copy), next (ahead)
                        self.tx_sens.alive[1] = a & 15
                        pose = self.tx_sens.encode(v, k)[1]
                        self._send(pose.arbitration_id, pose.data)
                elif self.mode == "actuators" and fid == IDS_FD["act"] and tick is not None:
                    self.tx_act.alive[0] = (alive + 1) & 15
                    (a,) = self.tx_act.encode([0.4, 0.4, -0.4, -0.4, 800.0], tick)
                    self._send(a.arbitration_id, a.data)
        except Exception as exc:  # surfaced by the test
            self.error = exc

    def _auth(self, fid, d):
        if fid not in IDS_AUTH.values():
            return
        lay = frame_layouts()[fid]
        self._send(fid, d)                                   # a replay, byte for byte
        bad = bytearray(d)
        bad[5] ^= 0x10                                       # a value bit changed, CRC made valid again
        bad[0] = e2e_crc(lay.data_id, bad)
        self._send(fid, bad)
        tick12 = (d[1] >> 4) | (d[2] << 4)
        if fid == IDS_AUTH["sync"] and (d[5] >> 5) & 1 and not self.stop_sent and tick12 >= STOP_AT_TICK:
            stop = bytearray(d)
            stop[5] &= ~(1 << 5)                             # sync_run (bit 45) = 0
            stop[1] = (stop[1] & 0xF0) | ((stop[1] + 1) & 0x0F)
            stop[0] = e2e_crc(lay.data_id, stop)
            self._send(fid, stop)
            self.stop_sent = True


def _fly(tmp_path, name, mode, can_auth=None):
    out = str(tmp_path / name)
    with RemoteHub(max_lifetime_s=240.0) as hub:
        bus = hub.bus_config().open()
        rogue = Rogue(bus, mode)
        rogue.start()
        try:
            kw = {"can_auth": can_auth} if can_auth else {}
            s = run_mission_can("waypoints", duration=DURATION_S, ts=0.1, out_dir=out, progress=False, plots=False,
                                can_interface="remote", can_channel=hub.url, timeout_s=180.0, **kw)
        finally:
            rogue.halt.set()
            rogue.join(10)
            bus.shutdown()
    assert rogue.error is None, rogue.error
    with open(os.path.join(out, "firmware_result.json")) as fh:
        fres = json.load(fh)
    with open(os.path.join(out, "plant_result.json")) as fh:
        pres = json.load(fh)
    return s, fres, pres, rogue, out


@pytest.fixture(scope="module")
def sensor_rogue_run(tmp_path_factory):
    return _fly(tmp_path_factory.mktemp("rogue"), "sensors", "sensors")


def test_rogue_sensor_frames_are_a_link_conflict_and_its_stop_is_rejected(sensor_rogue_run):
    """Without --can-auth: the second sender is a conflict -> LINK_CONFLICT -> FAILSAFE at that tick; the forged
    stops (one of another session, one with the plant's session copied off the wire) do not end the firmware,
    which flies every planned tick."""
    s, fres, pres, rogue, out = sensor_rogue_run
    assert rogue.stop_sent and rogue.stop2_sent and rogue.sent.get(IDS_FD["pose"], 0) > 10
    counts = fres["rx_counts"]
    assert counts["conflict"] >= 1 and counts["session"] == 1, counts
    # the copied-session stop, when it raced ahead of the plant (a late one is merely stale): accepted, then the
    # plant's own HIL_SYNC of that tick conflicted with it and the firmware flew on
    revoked = fres["link_conflicts"]["stops_revoked"]
    assert revoked <= 1 and fres["link_conflicts"]["by_group"]["sync"] >= revoked
    assert "LINK_CONFLICT" in fres["faults_latched"] and fres["final_mode"] == "FAILSAFE"
    lc = fres["link_conflicts"]
    # (frames read after the last step, while the stop drains, are counted but no longer acted on)
    assert 1 <= lc["count"] <= counts["conflict"] + counts["session"] and lc["by_group"]["sensor"] >= 1
    # FAILSAFE at the latest from the tick the conflict was seen on (the command comes before that tick's step;
    # after the merge the plausibility checks may fail safe a tick earlier) to the end
    assert lc["first_tick"] is not None and fres["failsafe_tick"] <= lc["first_tick"]
    cols, F = read_csv(os.path.join(out, "firmware_ticks.csv"))
    mode = F[:, cols.index("fw_mode")]
    assert np.all(mode[F[:, 0] >= lc["first_tick"]] == 3)          # Mode.FAILSAFE
    assert any(c[1] == "link_conflict" and c[3] for c in fres["commands"])
    # the forged stop did not end the run: every planned tick flown, the plant's own stop ended it
    assert fres["ticks_done"] == N_TICKS and "early" not in fres["reason"], fres["reason"]
    assert fres["reason"].startswith("run ended in FAILSAFE") and fres["exit_status"] == 1
    assert pres["exit_status"] == 0 and pres["ticks_done"] == N_TICKS
    assert s["exit_status"] == 1 and s["link"]["final_mode"] == "FAILSAFE"


# The rogue can win the race for tick k + 1 before the conflict shows: the per-tick plausibility checks of the
# vehicle step (Fault.SENSOR_JUMP) are what keep its absurd values out.
def test_rogue_absurd_values_are_rejected_by_plausibility(sensor_rogue_run):
    s, fres, pres, rogue, out = sensor_rogue_run
    cols, F = read_csv(os.path.join(out, "firmware_ticks.csv"))
    z_used = F[:, cols.index("fw_z_ft")]
    assert "SENSOR_JUMP" in fres["faults_latched"]
    assert np.nanmax(z_used) < 500.0             # the firmware never flew on 999 ft


def test_rogue_actuator_frames_end_the_plant_run_with_a_reason(tmp_path):
    """A second sender on the actuator frames: the plant ends the run at that tick (its actuators not applied),
    stops the firmware and says why; both exit 1."""
    s, fres, pres, rogue, out = _fly(tmp_path, "act", "actuators")
    assert rogue.sent.get(IDS_FD["act"], 0) >= 1
    assert pres["exit_status"] == 1 and "second sender on the actuator frames" in pres["reason"], pres["reason"]
    assert pres["rx_counts"]["conflict"] >= 1 and pres["conflicts"]["actuator"] >= 1
    assert pres["ticks_done"] < N_TICKS
    assert fres["exit_status"] == 1 and "stopped the run early" in fres["reason"], fres["reason"]
    assert s["exit_status"] == 1
    # applied actuators never the rogue's (rudders 0.4 rad, shaft 800 rpm)
    res, _, _ = load_run(out)
    assert res.ticks >= 1 and not np.any(res.applied[:, 4] >= 799.0)


def test_rogue_without_the_key_gets_nothing_used(tmp_path):
    """With --can-auth: every rogue frame (replays, tampered copies with valid CRCs, a forged stop) is rejected as
    auth on the IDs the node receives, nothing else is rejected, and the mission is bit-identical to the quantised
    in-process mission (the run without a rogue)."""
    from hil_bridge.links import QuantizedInprocLink
    from hil_bridge.scenarios.missions import run_mission

    key = tmp_path / "can.key"
    key.write_text(os.urandom(32).hex())
    s, fres, pres, rogue, out = _fly(tmp_path, "auth", "auth", can_auth=str(key))
    assert rogue.stop_sent and sum(rogue.sent.values()) > 4 * N_TICKS
    # both nodes flew every tick and ended well (the 20 s run is too short for the path to resolve, so the
    # mission's own verdict is "not resolved", the one reason)
    assert all(v["exit_status"] == 0 for v in s["link"]["nodes"].values()), s["link"]["nodes"]
    assert not s["completed"] and "resolve" in s["reason"], s["reason"]
    fc, pc = fres["rx_counts"], pres["rx_counts"]
    to_fw = sum(rogue.sent.get(i, 0) for i in FW_RX_AUTH)
    to_plant = sum(n for i, n in rogue.sent.items() if i not in FW_RX_AUTH)
    # every rogue frame the firmware read on its IDs: auth; on the plant's IDs: unknown to it; nothing else
    assert 0 < fc["auth"] <= to_fw and fc["unknown_id"] <= to_plant
    assert {k: v for k, v in fc.items() if v and k not in ("accepted", "auth", "unknown_id")} == {}, fc
    assert 0 < pc["auth"] <= to_plant and pc["unknown_id"] <= to_fw
    assert {k: v for k, v in pc.items() if v and k not in ("accepted", "auth", "unknown_id")} == {}, pc
    # none used: the firmware accepted exactly the plant's frames
    assert fc["accepted"] == pres["sent"]["sync"] + pres["sent"]["sensor"]
    assert fres["faults_latched"] == [] and fres["final_mode"] == "MISSION" and fres["link_conflicts"]["count"] == 0
    assert fres["link_conflicts"]["can_auth"] and pres["can_auth"]
    _, ref = run_mission("waypoints", duration=DURATION_S, ts=0.1, link_obj=QuantizedInprocLink())
    res, _, _ = load_run(out)
    assert res.ticks == ref.ticks == N_TICKS
    for name in ("actuators", "state", "applied", "telemetry"):
        assert np.array_equal(getattr(res, name), getattr(ref, name)), name
    assert res.fresh.all()
