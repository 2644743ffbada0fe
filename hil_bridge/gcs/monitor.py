"""A small ground station: watch, tune and command the vehicle over MAVLink 2 (pymavlink).

:class:`GroundStation` listens (default ``udpin:127.0.0.1:14550``), keeps the last message of every type,
the NAMED_VALUE_FLOAT table, recent STATUSTEXTs and link statistics, and offers the parameter, mission and
command protocols as blocking calls with bounded waits. :func:`run_monitor` draws a live terminal view that
refreshes in place (ANSI home + clear) and, with ``plot``, a live matplotlib window, or a PNG rewritten
every few seconds when there is no display.
"""
from __future__ import annotations

import collections
import math
import os
import struct
import sys
import time

os.environ.setdefault("MAVLINK20", "1")

from hil_bridge.mavlink import modes as md  # noqa: E402
from hil_bridge.mavlink.loopback import pin_to_loopback  # noqa: E402
from hil_bridge.mavlink.endpoint import ALLOWED_UNSIGNED, pwm_to_shaft, pwm_to_surface  # noqa: E402
from hil_bridge.mavlink.geo import DEFAULT_HOME, FT, Home  # noqa: E402
from hil_bridge.mavlink.items import MissionItem  # noqa: E402
from hil_bridge.mavlink.signing import Signing  # noqa: E402

__all__ = ["GroundStation", "run_monitor", "MODE_NAMES", "MISSION_RESULTS"]

#: the vehicle's reported ``custom_mode`` (:mod:`hil_bridge.mavlink.modes`) -> firmware mode name
MODE_NAMES = {md.heartbeat_mode(m, False)[3]: m.name for m in md.vehicle.Mode}
MISSION_RESULTS = {0: "ACCEPTED", 1: "ERROR", 2: "UNSUPPORTED_FRAME", 3: "UNSUPPORTED", 4: "NO_SPACE", 5: "INVALID",
                   6: "INVALID_PARAM1", 7: "INVALID_PARAM2", 8: "INVALID_PARAM3", 9: "INVALID_PARAM4",
                   10: "INVALID_PARAM5_X", 11: "INVALID_PARAM6_Y", 12: "INVALID_PARAM7", 13: "INVALID_SEQUENCE",
                   14: "DENIED", 15: "OPERATION_CANCELLED"}


class GroundStation:
    """pymavlink ground-station client (sysid 255, compid 190).

    Parameters
    ----------
    url : str
    signing_key : bytes, optional
        Sign outgoing; incoming must be signed with it (HEARTBEAT/RADIO_STATUS accepted unsigned), checked
        by :class:`~hil_bridge.mavlink.signing.Signing` (signature before timestamps).
    signing_state : str, optional
        Persist the signing timestamps there (see :class:`~hil_bridge.mavlink.signing.Signing`).
    log : str, optional
        Record every received message to this ``.tlog`` (pymavlink's timestamped format).
    home : Home
        The vehicle's home point, to show positions in local ft.

    Raises
    ------
    ConnectionError
        The connection cannot be opened (port in use, refused, bad address).
    """

    def __init__(self, url="udpin:127.0.0.1:14550", signing_key=None, log=None, home: Home = DEFAULT_HOME,
                 target_system=1, target_component=1, signing_state=None):
        from pymavlink import mavutil
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=255, source_component=190, dialect="common")
            pin_to_loopback(self.conn)       # udpout: receive from 127.0.0.1 only, never the wildcard address
        except (OSError, OverflowError, ValueError) as exc:
            # bind/connect failures (port in use, refused, port > 65535, bad host) as one exception the
            # caller can report on one line
            raise ConnectionError(f"cannot open {url}: {getattr(exc, 'strerror', None) or exc}") from None
        self.signing = None
        try:
            if signing_key is not None:
                self.signing = Signing(signing_key, signing_state, allow_unsigned=ALLOWED_UNSIGNED)
                self.signing.install(self.conn.mav)
            # .tlog: 8-byte big-endian microseconds since the epoch, then the raw packet (pymavlink's format;
            # its udp connection does not write the log itself)
            self._log = open(log, "wb") if log else None
        except BaseException:
            self.conn.close()       # no socket left bound behind a failed construction
            raise
        self.home = home
        self.ts, self.tc = target_system, target_component
        self.last = {}
        self.named = {}
        self.texts = collections.deque(maxlen=6)
        self.counts = collections.Counter()
        self.t_start = time.monotonic()
        self.last_heartbeat = None
        self.heartbeats = 0
        self.history = collections.deque(maxlen=6000)

    # ------------------------------------------------------------ receiving
    def _take(self, m):
        typ = m.get_type()
        self.counts[typ] += 1
        if typ == "BAD_DATA":
            return
        if self._log is not None:
            self._log.write(struct.pack(">Q", int(time.time() * 1e6) & ~3) + bytes(m.get_msgbuf()))
        if m.get_srcSystem() != self.ts:
            return
        self.last[typ] = m
        if typ == "HEARTBEAT" and m.get_srcComponent() == self.tc:
            self.last_heartbeat = time.monotonic()
            self.heartbeats += 1
        elif typ == "NAMED_VALUE_FLOAT":
            self.named[m.name] = m.value
        elif typ == "STATUSTEXT":
            self.texts.append(m.text)
        elif typ == "GLOBAL_POSITION_INT":
            x, y = self.home.int_to_ft(m.lat, m.lon)
            n = self.named
            self.history.append((m.time_boot_ms / 1000.0, x, y, -m.relative_alt / 1000.0 / FT,
                                 n.get("C_GP", math.nan), n.get("D_GP", math.nan), n.get("S_GP", math.nan),
                                 n.get("C_TRK", math.nan), n.get("D_TRK", math.nan), n.get("S_TRK", math.nan)))

    def update(self, timeout=0.0) -> int:
        """Receive what arrived (waiting up to ``timeout`` for the first message); returns the count."""
        n = 0
        if self.signing is not None:
            self.signing.service()
        m = self.conn.recv_match(blocking=timeout > 0, timeout=timeout if timeout > 0 else None)
        while m is not None:
            self._take(m)
            n += 1
            m = self.conn.recv_match(blocking=False)
        return n

    def wait(self, types, timeout=2.0, cond=None):
        """The next message of ``types`` (optionally meeting ``cond``) within ``timeout`` s, else None."""
        t_end = time.monotonic() + timeout
        types = [types] if isinstance(types, str) else list(types)
        while True:
            left = t_end - time.monotonic()
            if left <= 0:
                return None
            if self.signing is not None:
                self.signing.service()
            m = self.conn.recv_match(blocking=True, timeout=min(left, 0.2))
            if m is None:
                continue
            self._take(m)
            if m.get_type() in types and m.get_srcSystem() == self.ts and (cond is None or cond(m)):
                return m

    def wait_vehicle(self, timeout=10.0) -> bool:
        """True once a HEARTBEAT from the vehicle arrived."""
        return self.wait("HEARTBEAT", timeout, cond=lambda m: m.get_srcComponent() == self.tc) is not None

    # ------------------------------------------------------------ parameters
    def list_params(self, timeout=5.0) -> dict:
        """{name: value} of every parameter, in index order (missing ones re-requested by index)."""
        self.conn.mav.param_request_list_send(self.ts, self.tc)
        got, count = {}, None
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end and (count is None or len(got) < count):
            m = self.wait("PARAM_VALUE", min(0.5, max(0.01, t_end - time.monotonic())))
            if m is None:
                if count is not None:
                    for i in range(count):
                        if i not in got:
                            self.conn.mav.param_request_read_send(self.ts, self.tc, b"", i)
                continue
            count = m.param_count
            got[m.param_index] = (m.param_id, m.param_value)
        if count is None or len(got) < count:
            raise TimeoutError(f"parameter list incomplete: {len(got)} of {count}")
        return {got[i][0]: got[i][1] for i in sorted(got)}

    def set_param(self, name: str, value: float, timeout=2.0) -> tuple:
        """PARAM_SET; returns (accepted, value echoed, reason text or '')."""
        self.texts.clear()
        self.conn.mav.param_set_send(self.ts, self.tc, name.encode(), float(value), 9)
        m = self.wait("PARAM_VALUE", timeout, cond=lambda m: m.param_id == name)
        if m is None:
            self.update(0.2)
            why = self.texts[-1] if self.texts else "no answer"
            return False, None, why
        import numpy as np
        ok = np.float32(m.param_value) == np.float32(value)
        self.update(0.1)
        why = "" if ok else (self.texts[-1] if self.texts else "refused")
        return bool(ok), m.param_value, why

    # ------------------------------------------------------------ missions
    def upload(self, items, timeout=5.0) -> int:
        """Upload mission items; returns the MAV_MISSION_RESULT of the final MISSION_ACK (-1: no answer)."""
        items = list(items)
        self.conn.mav.mission_count_send(self.ts, self.tc, len(items), 0)
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            m = self.wait(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], t_end - time.monotonic())
            if m is None:
                break
            if m.get_type() == "MISSION_ACK":
                return int(m.type)
            it = items[m.seq]
            self.conn.mav.mission_item_int_send(self.ts, self.tc, it.seq, it.frame, it.command, it.current,
                                                it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                                                it.x, it.y, it.z, 0)
        return -1

    def download(self, timeout=5.0) -> tuple:
        """Download the mission items."""
        self.conn.mav.mission_request_list_send(self.ts, self.tc, 0)
        c = self.wait("MISSION_COUNT", timeout)
        if c is None:
            raise TimeoutError("no MISSION_COUNT")
        out = []
        for seq in range(c.count):
            for _ in range(3):
                self.conn.mav.mission_request_int_send(self.ts, self.tc, seq, 0)
                m = self.wait("MISSION_ITEM_INT", 1.0, cond=lambda m: m.seq == seq)
                if m is not None:
                    out.append(MissionItem.from_msg(m))
                    break
            else:
                raise TimeoutError(f"mission item {seq} not received")
        self.conn.mav.mission_ack_send(self.ts, self.tc, 0, 0)
        return tuple(out)

    # ------------------------------------------------------------ commands
    def command(self, cmd: int, *params, timeout=2.0):
        """COMMAND_LONG; returns the MAV_RESULT of its COMMAND_ACK (None: no answer)."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(self.ts, self.tc, cmd, 0, *p)
        m = self.wait("COMMAND_ACK", timeout, cond=lambda m: m.command == cmd)
        return None if m is None else int(m.result)

    def close(self):
        if self.signing is not None:
            try:
                self.signing.close()
            except OSError:
                pass
            self.signing = None
        if self._log is not None:
            self._log.close()
            self._log = None
        self.conn.close()

    # ------------------------------------------------------------ view
    def render(self) -> str:
        """The terminal view as text."""
        L = self.last
        now = time.monotonic()
        age = None if self.last_heartbeat is None else now - self.last_heartbeat
        lines = []
        hb = L.get("HEARTBEAT")
        if hb is None:
            lines.append("waiting for the vehicle's HEARTBEAT ...")
        else:
            mode = MODE_NAMES.get(hb.custom_mode, md.mode_name(hb.custom_mode))
            armed = "ARMED" if hb.base_mode & 128 else "disarmed"
            link = "LINK LOST" if age is not None and age > 4.5 else f"heartbeat {age:.1f} s ago"
            lines.append(f"mode {mode:8s} {armed:8s}  status {hb.system_status}  {link}")
        g, a, hud = L.get("GLOBAL_POSITION_INT"), L.get("ATTITUDE"), L.get("VFR_HUD")
        if g is not None:
            x, y = self.home.int_to_ft(g.lat, g.lon)
            lines.append(f"t {g.time_boot_ms / 1000:8.1f} s   x {x:8.1f} ft  y {y:8.1f} ft  depth {-g.relative_alt / 304.8:7.2f} ft"
                         f"  heading {g.hdg / 100:6.1f} deg")
        if a is not None:
            lines.append(f"roll {math.degrees(a.roll):6.2f}  pitch {math.degrees(a.pitch):6.2f}  yaw {math.degrees(a.yaw):7.2f} deg"
                         f"   rates {a.rollspeed:+.3f} {a.pitchspeed:+.3f} {a.yawspeed:+.3f} rad/s")
        if hud is not None:
            lines.append(f"speed {hud.airspeed / FT:5.2f} ft/s  climb {hud.climb / FT:+6.2f} ft/s  throttle {hud.throttle:3d} %")
        sv = L.get("SERVO_OUTPUT_RAW")
        if sv is not None:
            lines.append(f"rudder {pwm_to_surface(sv.servo1_raw):+.3f} rad  planes {pwm_to_surface(sv.servo3_raw):+.3f} rad"
                         f"  shaft {pwm_to_shaft(sv.servo5_raw):6.1f} RPM")
        nav = L.get("NAV_CONTROLLER_OUTPUT")
        mc = L.get("MISSION_CURRENT")
        if nav is not None or mc is not None:
            parts = []
            if mc is not None:
                parts.append(f"mission item {mc.seq}/{mc.total}")
            if nav is not None:
                parts.append(f"range {nav.wp_dist / FT:6.1f} ft  cross-track {nav.xtrack_error / FT:+6.2f} ft"
                             f"  depth err {nav.alt_error / FT:+6.2f} ft")
            lines.append("  ".join(parts))
        n = self.named
        for ch, label in (("C", "course"), ("D", "depth "), ("S", "surge ")):
            if f"{ch}_H1" in n:
                lines.append(f"theta {label} h1 {n[f'{ch}_H1']:+10.4g} k1 {n[f'{ch}_K1']:+10.4g} gp {n[f'{ch}_GP']:+10.4g}"
                             f"   track err {n[f'{ch}_TRK']:+9.4g}")
        if "PARAM_VER" in n:
            lines.append(f"param version {int(n['PARAM_VER'])}  rebuild pending {int(n.get('RBLD_PEND', 0))}"
                         f"  adapting {int(n.get('ADAPTING', 0))}")
        ss = L.get("SYS_STATUS")
        el = max(1e-9, now - self.t_start)
        total = sum(v for k, v in self.counts.items() if k != "BAD_DATA")
        rej = self.conn.mav.signing.reject_count
        lines.append(f"link  {total} msgs ({total / el:.0f}/s)  bad {self.counts['BAD_DATA']}  signing rejects {rej}")
        if ss is not None:
            present = ss.onboard_control_sensors_present & ~md.PREARM_BIT   # pre-arm is not a sensor
            healthy = ss.onboard_control_sensors_health & present == present
            lines.append(f"faults  sensors {'ok' if healthy else 'UNHEALTHY'}  input rejects {ss.errors_count1}"
                         f"  stale {ss.errors_count2}  watchdog trips {ss.errors_count3}  vehicle comm errors {ss.errors_comm}")
        for t in list(self.texts)[-4:]:
            lines.append(f"> {t}")
        return "\n".join(lines)


def _plotter(path):
    """Returns draw(gs) that updates a figure: live window when a display exists, else a PNG at ``path``."""
    import matplotlib
    headless = not os.environ.get("DISPLAY") or matplotlib.get_backend().lower() == "agg"
    if headless:
        matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axs = plt.subplots(3, 1, figsize=(8, 8))
    if not headless:
        plt.ion()
        plt.show(block=False)

    def draw(gs):
        if not gs.history:
            return None
        h = np.array(gs.history)
        for ax in axs:
            ax.clear()
        axs[0].plot(h[:, 2], h[:, 1], label="track")
        axs[0].set_xlabel("y (ft, east)"); axs[0].set_ylabel("x (ft, north)")
        axs[1].plot(h[:, 0], h[:, 3], label="depth")
        axs[1].invert_yaxis(); axs[1].set_ylabel("depth (ft)")
        for i, lab in ((4, "course g_p"), (5, "depth g_p"), (6, "surge g_p")):
            axs[2].plot(h[:, 0], h[:, i], label=lab)
        axs[2].set_xlabel("t (s)"); axs[2].set_ylabel("theta g_p"); axs[2].legend(loc="best", fontsize=8)
        fig.tight_layout()
        if headless:
            fig.savefig(path, dpi=80)
            return path
        fig.canvas.draw_idle()
        fig.canvas.flush_events()
        return None

    return draw


def run_monitor(gs: GroundStation, duration=None, refresh_s=0.5, plot=None, plot_every_s=3.0, out=sys.stdout) -> int:
    """Live view until ``duration`` s passed (None: until Ctrl-C). Returns the number of screen refreshes."""
    draw = _plotter(plot) if plot else None
    t0 = time.monotonic()
    next_plot = t0 + 1.0
    frames = 0
    try:
        while duration is None or time.monotonic() - t0 < duration:
            t_end = time.monotonic() + refresh_s
            while time.monotonic() < t_end:
                gs.update(timeout=min(0.05, max(0.001, t_end - time.monotonic())))
            out.write("\x1b[H\x1b[2J" + gs.render() + "\n")
            out.flush()
            frames += 1
            if draw is not None and time.monotonic() >= next_plot:
                draw(gs)
                next_plot = time.monotonic() + plot_every_s
    except KeyboardInterrupt:
        pass
    if draw is not None:
        draw(gs)
    return frames
