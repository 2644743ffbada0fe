"""Mission figures (thesis Figures 4-12..4-16) and the per-tick CSV."""
from __future__ import annotations

import os

import numpy as np

__all__ = ["plot_mission", "plot_mission_figure", "write_csv"]


def write_csv(res, path) -> str:
    """Every tick: time, plant state, sensors, applied actuators, telemetry (header names carry units)."""
    from firmware_py.vehicle import SENSOR_FIELDS, TELEMETRY_FIELDS
    from sim_plant.auv import INPUT_NAMES, STATE_NAMES

    cols = (["t_s"] + [f"plant_{n}" for n in STATE_NAMES] + [f"sens_{n}" for n in SENSOR_FIELDS] + ["fresh"]
            + [f"applied_{n}" for n in INPUT_NAMES] + [f"fw_{n}" for n in TELEMETRY_FIELDS])
    data = np.column_stack([res.t_s, res.state, res.sensors, res.fresh.astype(float), res.applied, res.telemetry])
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.9g")
    return path


def _axes_data(res):
    from firmware_py.vehicle import Mode
    sel = res.telem("mode") == Mode.MISSION
    t = res.telem("mission_t_s")[sel]
    g = lambda n: res.telem(n)[sel]  # noqa: E731
    return sel, t, g


def _xy(ax, t, g, title):
    ax.plot(g("ref_y_ft"), g("ref_x_ft"), "k--", lw=1, label="reference point")
    ax.plot(g("y_ft"), g("x_ft"), "C0", lw=1.5, label="AUV")
    ax.plot(g("y_ft")[0], g("x_ft")[0], "C0o")
    ax.plot(g("ref_y_ft")[0], g("ref_x_ft")[0], "ko")
    ax.set_xlabel("Y east (ft)")
    ax.set_ylabel("X north (ft)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title)
    ax.legend(fontsize=8)


def plot_mission_figure(res, summary, path) -> str:
    """One figure: XY track, depth, range, theta of the three channels."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sel, t, g = _axes_data(res)
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    _xy(axes[0][0], t, g, f"{summary['mission']}: XY track")
    ax = axes[0][1]
    ax.plot(t, g("ref_z_ft"), "k--", label="reference")
    ax.plot(t, g("z_ft"), "C0", label="AUV")
    ax.invert_yaxis()
    ax.set_xlabel("t (s)"); ax.set_ylabel("depth (ft)"); ax.set_title("depth"); ax.legend(fontsize=8)
    ax = axes[0][2]
    ax.plot(t, g("range_ft"), "C0")
    if summary.get("resolve_time_s") is not None:
        ax.axvline(summary["resolve_time_s"], color="C3", ls=":", label=f"resolved {summary['resolve_time_s']:.1f} s")
        ax.legend(fontsize=8)
    ax.set_xlabel("t (s)"); ax.set_ylabel("range (ft)"); ax.set_title("range to the reference point")
    for ax, (pre, name) in zip(axes[1], (("crs", "course"), ("dep", "depth"), ("spd", "surge"))):
        for lab in ("h1", "k1", "gp"):
            v = g(f"{pre}_{lab}")
            ax.plot(t, v, label=lab)
        ax.set_title(f"theta {name}")
        ax.set_xlabel("t (s)")
        ax.legend(fontsize=8)
        if pre == "spd":
            ax.set_yscale("symlog", linthresh=1.0)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_mission(res, summary, out_dir) -> list:
    """Figures into ``out_dir``: xy.png, depth.png, range.png, theta.png, mission.png; returns the paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sel, t, g = _axes_data(res)
    paths = []

    def save(fig, name):
        p = os.path.join(out_dir, name)
        fig.tight_layout()
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)

    fig, ax = plt.subplots(figsize=(7, 7))
    _xy(ax, t, g, f"{summary['mission']}: XY track")
    save(fig, "xy.png")
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, g("ref_z_ft"), "k--", label="reference"); ax.plot(t, g("z_ft"), label="AUV")
    ax.invert_yaxis(); ax.set_xlabel("t (s)"); ax.set_ylabel("depth (ft)"); ax.legend()
    save(fig, "depth.png")
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, g("range_ft")); ax.set_xlabel("t (s)"); ax.set_ylabel("range (ft)")
    save(fig, "range.png")
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for ax, (pre, name) in zip(axes, (("crs", "course"), ("dep", "depth"), ("spd", "surge"))):
        for lab in ("h1", "k1", "gp"):
            ax.plot(t, g(f"{pre}_{lab}"), label=lab)
        ax.set_ylabel(f"theta {name}")
        ax.legend(fontsize=8)
    axes[-1].set_xlabel("t (s)")
    save(fig, "theta.png")
    paths.append(plot_mission_figure(res, summary, os.path.join(out_dir, "mission.png")))
    return paths


def plot_r0_sweep(rows, path: str) -> str:
    """Mean range, mean error to the following point and mean cross-track error against R0 (ch. IV.D.4)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    r0 = [r["r0_ft"] for r in rows]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(r0, [r["range_mean_ft"] for r in rows], "o-", label="mean range to the reference point")
    ax.plot(r0, [r["follow_err_mean_ft"] for r in rows], "s-", label="mean error to the following point")
    ax.plot(r0, [r["cross_track_mean_ft"] for r in rows], "^-", label="mean cross-track error")
    ax.set_xlabel("following range R0 (ft)")
    ax.set_ylabel("ft")
    ax.set_title("Waypoint mission: following-range sweep (thesis: best at 6 ft)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
