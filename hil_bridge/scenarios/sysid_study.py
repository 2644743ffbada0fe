"""AUV channel identification study (thesis ch. IV.D.2.b, Tables 4-1..4-3, Figures 4-9..4-11).

The NPS AUV plant is trimmed straight and level at ``speed_fps`` (default 2 ft/s) and one channel at a
time is excited by a square wave, as in the thesis:

- course: rudder +-0.4 rad at 0.075 rad/s; output course rate psi_dot (rad/s);
- depth: planes +-0.4 rad at 0.025 rad/s; output depth rate z_dot (ft/s);
- surge: shaft 480/260 RPM at 0.05 rad/s; output surge u (ft/s).

Identification data are deviations from the trim point: input = command - trim command (surfaces: the
angle itself, trim 0; shaft: RPM - trim RPM, 436.6 at 2 ft/s) and output = measurement - trim value
(psi_dot - 0, z_dot - 0, u - speed). The square wave starts high at t = 0 from trim, so data start at rest.

Rudder and planes commands drive bow = -stern by default (``bow="opposite"``): the thesis treats stern and
bow actuators as one input with the bow receiving the negative signal, and so does the firmware. With the
plant's default mirrored bow rudder this reproduces the thesis's large-signal numbers (first-order DC gains
within ~6 %, full-rudder turn ~0.127 rad/s against pi/25). ``bow="none"`` drives the stern surfaces alone
(the input of the reference's *linear* identification; its +-0.4 rad large-signal gains come out ~30 %
(course) and ~10 % (depth) below the thesis's because of the cross-flow and speed-loss nonlinearity).
"""
from __future__ import annotations

import functools
import math
import sys

import numpy as np

from firmware_py.design import sysid
from sim_plant.actuators import ActuatorModel
from sim_plant.auv import AuvPlant, nps_auv
from sim_plant.sensors import SENSOR_INDEX, SensorModel
from sim_plant.trim import CHANNELS, channel_input_vector, trim_point

__all__ = ["EXCITATION", "THESIS_FIRST_ORDER", "THESIS_TABLES", "channel_data", "identify_channel",
           "run_sysid", "initial_channel_models", "plot_sysid"]

#: thesis square-wave excitation per channel: (low, high, frequency rad/s), default duration s
EXCITATION = {
    "course": {"low": -0.4, "high": 0.4, "w_rad_s": 0.075, "duration_s": 340.0, "svf_pole": 0.5},
    "depth": {"low": -0.4, "high": 0.4, "w_rad_s": 0.025, "duration_s": 500.0, "svf_pole": 0.3},
    "surge": {"low": 260.0, "high": 480.0, "w_rad_s": 0.05, "duration_s": 380.0, "svf_pole": 0.3},
}
#: thesis first-order fits at 2 ft/s (eq. 4-14, 4-16, 4-18): num, den
THESIS_FIRST_ORDER = {
    "course": ([-0.1672], [1.0, 0.499]),
    "depth": ([0.1832], [1.0, 0.08809]),
    "surge": ([0.0007173], [1.0, 0.1566]),
}
#: thesis Tables 4-1..4-3: (N, M) -> mean absolute error (inf where the thesis prints infinity)
THESIS_TABLES = {
    "course": {(1, 0): 0.0095, (2, 0): math.inf, (2, 1): 0.0148, (3, 0): math.inf, (3, 1): math.inf,
               (3, 2): 0.0060},
    "depth": {(1, 0): 0.000341, (2, 0): 0.000895, (2, 1): 0.000895, (3, 0): 0.000687, (3, 1): 0.000661,
              (3, 2): 0.000661, (4, 0): math.inf, (4, 1): 0.00101, (4, 2): 0.000120, (4, 3): 0.000120,
              (5, 0): 0.000873},
    "surge": {(1, 0): 0.00110, (2, 0): 0.00147, (2, 1): 0.00110, (3, 0): 0.00445, (3, 1): math.inf,
              (3, 2): 0.00128, (4, 0): 0.00468, (4, 1): math.inf, (4, 2): math.inf},
}
_OUTPUT = {"course": "psidot_rps", "depth": "zdot_fps", "surge": "u_fps"}
_UNITS = {"course": ("rad", "rad/s"), "depth": ("rad", "ft/s"), "surge": ("RPM", "ft/s")}


def _check_channel(channel):
    if channel not in CHANNELS:
        raise ValueError(f"channel must be one of {', '.join(CHANNELS)}, not {channel!r}")


def channel_data(channel: str, speed_fps: float = 2.0, ts_s: float = 0.1, duration_s: float | None = None,
                 params=None, bow: str = "opposite") -> dict:
    """Simulate one channel's square-wave identification experiment.

    Returns
    -------
    dict
        ``t`` (s), ``u`` (input deviation), ``y`` (output deviation) as ndarrays, ``u_trim``, ``y_trim``,
        ``ts_s``, ``channel``, ``input_units``, ``output_units``, ``bow``.
    """
    _check_channel(channel)
    if not (math.isfinite(speed_fps) and speed_fps > 0):
        raise ValueError(f"speed must be a positive number of ft/s, got {speed_fps!r}")
    if not (math.isfinite(ts_s) and ts_s > 0):
        raise ValueError("sample interval must be > 0")
    params = nps_auv() if params is None else params
    exc = EXCITATION[channel]
    duration_s = exc["duration_s"] if duration_s is None else float(duration_s)
    nsamp = int(round(duration_s / ts_s))
    x0, u0 = trim_point(params, speed_fps)
    plant = AuvPlant(params, x0=x0, actuators=ActuatorModel(initial=u0), h_max_s=min(ts_s, 0.1))
    sens = SensorModel()
    direction = channel_input_vector(channel, bow)
    out_idx = SENSOR_INDEX[_OUTPUT[channel]]
    if channel == "surge":
        u_trim = float(u0[4])
        y_trim = float(speed_fps)
    else:
        u_trim = 0.0
        y_trim = 0.0
    t = np.arange(nsamp) * ts_s
    u = np.empty(nsamp)
    y = np.empty(nsamp)
    meas = np.empty(len(SENSOR_INDEX))
    cmd = u0.copy()
    for k in range(nsamp):
        level = exc["high"] if math.sin(exc["w_rad_s"] * t[k]) >= 0.0 else exc["low"]
        y[k] = sens.measure(plant.x, out=meas)[out_idx] - y_trim
        if channel == "surge":
            cmd[4] = level
        else:
            cmd[:4] = u0[:4] + level * direction[:4]
        applied = plant.command(cmd)
        u[k] = (applied[4] if channel == "surge" else applied[0 if channel == "course" else 2]) - u_trim
        plant.step(ts_s)
    return {"t": t, "u": u, "y": y, "u_trim": u_trim, "y_trim": y_trim, "ts_s": ts_s, "channel": channel,
            "input_units": _UNITS[channel][0], "output_units": _UNITS[channel][1], "bow": bow}


def identify_channel(channel: str, speed_fps: float = 2.0, ts_s: float = 0.1, orders=None,
                     refine: bool = True, params=None, bow: str = "opposite", data=None) -> dict:
    """Identify one channel: data, all (N, M) models and the first-order summary (plain data)."""
    data = channel_data(channel, speed_fps, ts_s, params=params, bow=bow) if data is None else data
    lam = EXCITATION[channel]["svf_pole"]
    models = sysid.identify(data["u"], data["y"], data["ts_s"], orders=orders, lam=lam, refine=refine)
    fo = sysid.first_order_summary(models) if any(r["N"] == 1 and r["M"] == 0 for r in models) else None
    tnum, tden = THESIS_FIRST_ORDER[channel]
    return {
        "channel": channel, "speed_fps": speed_fps, "bow": bow, "svf_pole": lam, "refine": refine,
        "input_units": data["input_units"], "output_units": data["output_units"],
        "u_trim": data["u_trim"], "y_trim": data["y_trim"],
        "models": models, "first_order": fo,
        "thesis_first_order": {"num": tnum, "den": tden, "dc_gain": tnum[0] / tden[-1]},
        "data": data,
    }


def run_sysid(channels=CHANNELS, speed_fps: float = 2.0, ts_s: float = 0.1, refine: bool = True,
              params=None, bow: str = "opposite", progress: bool = False) -> dict:
    """Identify several channels; returns {channel: identify_channel(...)}."""
    out = {}
    for ch in channels:
        _check_channel(ch)
        if progress:
            sys.stderr.write(f"sysid: {ch} channel ...\n")
        out[ch] = identify_channel(ch, speed_fps, ts_s, refine=refine, params=params, bow=bow)
    return out


@functools.lru_cache(maxsize=8)
def _initial_models_cached(speed_fps: float, bow: str):
    res = {}
    for ch in CHANNELS:
        r = identify_channel(ch, speed_fps, orders=[(1, 0)], refine=True, bow=bow)
        fo = r["first_order"]
        res[ch] = (tuple(fo["num"]), tuple(fo["den"]))
    return res


def initial_channel_models(speed_fps: float = 2.0, bow: str = "opposite") -> dict:
    """Identified first-order (N=1, M=0) models per channel, for controller initial parameters.

    Parameters
    ----------
    speed_fps : float
        Trim speed of the identification experiment.
    bow : {"opposite", "none"}
        Rudder/planes drive used in the experiment (default bow = -stern, as the firmware drives them), see
        the module docstring.

    Returns
    -------
    dict
        ``{"course": (num, den), "depth": (num, den), "surge": (num, den)}``; num and den are lists
        (den monic, ``[1, a0]``). Computed once per process per (speed, bow); a fresh copy is returned.
    """
    if not (isinstance(speed_fps, (int, float)) and math.isfinite(speed_fps) and speed_fps > 0):
        raise ValueError(f"speed must be a positive number of ft/s, got {speed_fps!r}")
    cached = _initial_models_cached(float(speed_fps), bow)
    return {ch: (list(num), list(den)) for ch, (num, den) in cached.items()}


def plot_sysid(results: dict, path: str) -> None:
    """Figures 4-9..4-11: per channel, the data (input, output) and the first-order and best model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chans = list(results)
    fig, axes = plt.subplots(len(chans), 2, figsize=(12, 3.2 * len(chans)), squeeze=False)
    for row, ch in enumerate(chans):
        r = results[ch]
        d = r["data"]
        ax = axes[row][0]
        ax.plot(d["t"], d["u"], label=f"input deviation ({d['input_units']})")
        ax2 = ax.twinx()
        ax2.plot(d["t"], d["y"], color="C1", label=f"output deviation ({d['output_units']})")
        ax.set_title(f"{ch}: identification data")
        ax.set_xlabel("t (s)")
        ax.legend(loc="upper left", fontsize=8)
        ax2.legend(loc="upper right", fontsize=8)
        ax = axes[row][1]
        ax.plot(d["t"], d["y"], "k", lw=1.5, label="plant")
        stable = [mm for mm in r["models"] if mm["stable"]]
        best = min(stable, key=lambda mm: mm["mean_abs_error"]) if stable else None
        shown = [mm for mm in r["models"] if mm["N"] == 1 and mm["M"] == 0 and mm["stable"]]
        if best is not None and best not in shown:
            shown.append(best)
        for mm in shown:
            ym = sysid.simulate_tf(mm["num"], mm["den"], d["u"], d["ts_s"])
            ax.plot(d["t"], ym, "--", label=f"N={mm['N']} M={mm['M']} (MAE {mm['mean_abs_error']:.3g})")
        tn, td = THESIS_FIRST_ORDER[ch]
        ax.plot(d["t"], sysid.simulate_tf(tn, td, d["u"], d["ts_s"]), ":", label="thesis first order")
        ax.set_title(f"{ch}: models")
        ax.set_xlabel("t (s)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
